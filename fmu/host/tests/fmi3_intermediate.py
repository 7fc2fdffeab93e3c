"""quadcopter-fmi3.fmu's intermediate update and early return, through FMPy's FMI 3 API
(tests/fmi3.rs runs this):

Times are powers of two so that the sub-steps fall exactly where the arithmetic says: RK4 sub-steps of
at most SUB = 2^-10 s (param.max_internal_step), communication steps of 8 SUB, disturbance holds of
2^-6 s from 1 s.
1. with a callback, every step calls it after each of its eight sub-steps; the states read inside it
   equal, bit for bit, those of an instance without a callback stepped at SUB, and the steps' results
   equal those of an instance stepped at 8 SUB without a callback;
2. inside the callback only the intermediate variables can be read, and no other call is allowed;
3. an early return asked for at 5.5 SUB ends a step of 8 SUB at the first sub-step from there
   (6 SUB), reported as such, in the state of six steps of SUB.
Prints one line per check; exits non-zero on any failure.
"""
import sys

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave, fmi3Error, fmi3OK

fmu = sys.argv[1]
md = read_model_description(fmu)
assert md.coSimulation.providesIntermediateUpdate and md.coSimulation.canReturnEarlyAfterIntermediateUpdate
vr = {v.name: v.valueReference for v in md.modelVariables}
unzipdir = extract(fmu)
STATES = ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"]
S = [vr[n] for n in STATES]
SUB = 2.0 ** -10
STEP = 8 * SUB


def slave(name, **kw):
    s = FMU3Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    s.instantiate(**kw)
    s.enterInitializationMode(startTime=0.0)
    # A tilted, spinning start, so every state moves; the disturbance acts from 1 s.
    s.setFloat64([vr["initial.phi"], vr["initial.p"], vr["initial.q"]], [0.2, 0.5, -0.3])
    s.setFloat64([vr["F1"], vr["F2"], vr["F3"], vr["F4"]], [1.99, 1.95, 1.97, 1.96])
    s.setFloat64([vr["param.max_internal_step"], vr["param.disturbance_hold"]], [SUB, 2.0 ** -6])
    s.exitInitializationMode()
    return s


seen, problems = [], []
inside = {"slave": None}


def record(env, t, set_requested, get_allowed, finished, can_return_early, early_requested, early_time):
    try:
        assert get_allowed and not set_requested and finished
        seen.append((t, inside["slave"].getFloat64(S)))
    except Exception as e:  # an exception must not cross into C
        problems.append(repr(e))


watched = slave("watched", intermediateUpdate=record, requiredIntermediateVariables=S)
inside["slave"] = watched
fine, coarse = slave("fine"), slave("coarse")
fine_states, coarse_ends, watched_ends = [], [], []
STEPS = 192  # 1.5 s, across the disturbance's start
for k in range(STEPS):
    t = k * STEP
    _, terminate, early, last = watched.doStep(t, STEP)
    assert not early and not terminate and last == (k + 1) * STEP, (k, early, last)
    watched_ends.append(watched.getFloat64(S))
    coarse.doStep(t, STEP)
    coarse_ends.append(coarse.getFloat64(S))
    for j in range(8):
        fine.doStep(t + j * SUB, SUB)
        fine_states.append(fine.getFloat64(S))
assert not problems, problems
assert len(seen) == 8 * STEPS, len(seen)
for n, ((t, x), y) in enumerate(zip(seen, fine_states)):
    assert t == (n + 1) * SUB, (n, t)
    assert x == y, (n, t, x, y)
assert watched_ends == coarse_ends, "the callback changed the steps' results"
print(f"intermediate update: ok, {len(seen)} sub-steps equal to single steps of a sub-step, bit for bit")

# 2. Inside the callback: only intermediate variables, no other call.
refusals = []


def meddle(env, t, set_requested, get_allowed, finished, can_return_early, early_requested, early_time):
    s = inside["slave"]
    for name, attempt in (("fmi3GetFloat64", lambda: s.getFloat64([vr["meas.phi"]])),
                          ("fmi3DoStep", lambda: s.doStep(t, 0.001)),
                          ("fmi3GetFMUState", lambda: s.getFMUState()),
                          ("fmi3SetFloat64", lambda: s.setFloat64([vr["F1"]], [2.0]))):
        # A refusal is the FMU's own: that call returning fmi3Error (a Python error of ours, e.g.
        # a wrong argument, would be something else and is recorded as such).
        try:
            attempt()
            refusals.append((name, "accepted"))
        except FMICallException as e:
            refusals.append((name, "refused" if e.function == name and e.status == fmi3Error else repr(e)))
        except Exception as e:
            refusals.append((name, repr(e)))


meddler = slave("meddler", intermediateUpdate=meddle, requiredIntermediateVariables=[vr["x"]])
inside["slave"] = meddler
meddler.doStep(0.0, 2 * SUB)
want = [(n, "refused") for n in ("fmi3GetFloat64", "fmi3DoStep", "fmi3GetFMUState", "fmi3SetFloat64")]
assert refusals == want * 2, refusals
_, _, _, last = meddler.doStep(2 * SUB, SUB)
assert last == 3 * SUB
# A required intermediate variable that is not one: the instantiation is refused.
try:
    slave("greedy", intermediateUpdate=meddle, requiredIntermediateVariables=[vr["meas.phi"]])
    refused = False
except Exception as e:
    # fmpy's word for fmi3InstantiateCoSimulation returning NULL, nothing else.
    refused = str(e) == "Failed to instantiate FMU"
assert refused, "a non-intermediate required variable was accepted"
print("intermediate update refusals: ok")

# 3. Early return.
def stop_at(when):
    def cb(env, t, set_requested, get_allowed, finished, can_return_early, early_requested, early_time):
        early_requested[0] = True
        early_time[0] = when
    return cb


early_cb = stop_at(5.5 * SUB)
hasty = slave("hasty", earlyReturnAllowed=True, intermediateUpdate=early_cb)
_, terminate, early, hasty_last = hasty.doStep(0.0, STEP)
assert early and not terminate and hasty_last == 6 * SUB, (early, hasty_last)
hasty_at = hasty.getFloat64(S)
ref = slave("ref")
for j in range(6):
    ref.doStep(j * SUB, SUB)
assert hasty_at == ref.getFloat64(S), "the early return's state is not that of six sub-steps"
# Without earlyReturnAllowed the request is ignored: the step goes to its end.
patient = slave("patient", intermediateUpdate=stop_at(5.5 * SUB))
_, _, early, last = patient.doStep(0.0, STEP)
assert not early and last == STEP, (early, last)
print(f"early return: ok, a step of 8 sub-steps asked to stop at 5.5 returned after {hasty_last / SUB:.0f}")
