"""A controller written in Python, twice: `PD`, an object `pida.fly(..., controller=PD())` flies in
process, and `PidaPd`, the same object as an FMI 2.0 Co-Simulation FMU built by pythonfmu, which
`pida fly --controller-fmu PidaPd.fmu --component-config pd_map.toml` hosts (docs/fmi-components.md).

    pythonfmu build -f examples/python/pythonfmu/pd_controller.py   # writes PidaPd.fmu

`PD` is the position PD -> tilt -> attitude PD controller of docs/python.md, with its mixer. The FMU
takes r_k and x̂_k as inputs (with the flags that say which optional parts r_k has), the airframe as
fixed parameters, and answers u_k at fmi2DoStep(t_k, h) from the inputs set at t_k: the timing of
our component FMUs, so the two fly the same flight.
"""
import math

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

AIRFRAME = ["mass", "gravity", "arm_length", "yaw_coefficient", "max_thrust", "ixx", "iyy", "izz"]
STATE = ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"]


class PD:
    """Position PD -> tilt -> attitude PD, altitude PD, and a mixer that gives yaw the room left."""

    def setup(self, setup):
        self.P = setup["params"]

    def control(self, r, x):
        P = self.P
        m, g, l, c, fmax = P["mass"], P["gravity"], P["arm_length"], P["yaw_coefficient"], P["max_thrust"]
        phi, theta, psi, p, q, rr = x[6:12]
        u, v, w = x[3:6]
        sf, cf, st, ct, sp, cp = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta), math.sin(psi), math.cos(psi)
        vn = ct * cp * u + (sf * st * cp - cf * sp) * v + (cf * st * cp + sf * sp) * w  # body -> NED
        ve = ct * sp * u + (sf * st * sp + cf * cp) * v + (cf * st * sp - sf * cp) * w
        vd = -st * u + sf * ct * v + cf * ct * w
        att, vel = list(r["attitude"]), r["velocity"] or [0.0, 0.0, 0.0]
        if r["position"] is not None:
            ff = r["acceleration"] or [0.0, 0.0]
            a_n = 2.25 * (r["position"][0] - x[0]) + 3.0 * (vel[0] - vn) + ff[0]
            a_e = 2.25 * (r["position"][1] - x[1]) + 3.0 * (vel[1] - ve) + ff[1]
            fwd, right = a_n * cp + a_e * sp, -a_n * sp + a_e * cp
            att[1] = max(-0.35, min(0.35, math.atan(-fwd / g)))
            att[0] = max(-0.35, min(0.35, math.atan(right / g)))
        t_phi = P["ixx"] * (225 * (att[0] - phi) - 24 * p)
        t_theta = P["iyy"] * (225 * (att[1] - theta) - 24 * q)
        t_psi = P["izz"] * (4 * math.atan2(math.sin(att[2] - psi), math.cos(att[2] - psi)) - 3.6 * rr)
        total = m * (g + 4 * (r["altitude"] + x[2]) + 3 * (vel[2] + vd)) / max(0.5, cf * ct)
        base = [total / 4 - t_theta / (2 * l), total / 4 + t_phi / (2 * l),
                total / 4 + t_theta / (2 * l), total / 4 - t_phi / (2 * l)]
        room = max(0.0, min(min(base), fmax - max(base)))
        yaw = max(-room, min(room, t_psi / (4 * c)))
        f = [base[0] - yaw, base[1] + yaw, base[2] - yaw, base[3] + yaw]
        return [max(0.0, min(fmax, fi)) for fi in f]


class PidaPd(Fmi2Slave):
    author = "pida-cosim"
    description = "The PD controller of docs/python.md as an FMU: r_k and x_hat_k in, F1..F4 out"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # The paper's airframe; a host sets the run's (pd_map.toml's parameters_set).
        defaults = {"mass": 0.8, "gravity": 9.81, "arm_length": 0.2, "yaw_coefficient": 3e-5,
                    "max_thrust": 4.0, "ixx": 0.0152, "iyy": 0.0152, "izz": 0.0276}
        for name in AIRFRAME:
            setattr(self, name, defaults[name])
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        self.ref = {"phi": 0.0, "theta": 0.0, "psi": 0.0, "altitude": 0.0, "north": 0.0, "east": 0.0,
                    "accel_north": 0.0, "accel_east": 0.0, "vel_north": 0.0, "vel_east": 0.0, "vel_up": 0.0}
        for name in self.ref:
            setattr(self, f"ref_{name}", 0.0)
            self.register_variable(Real(f"ref_{name}", causality=Fmi2Causality.input))
        for name in ["position_valid", "acceleration_valid", "velocity_valid"]:
            setattr(self, f"ref_{name}", False)
            self.register_variable(Boolean(f"ref_{name}", causality=Fmi2Causality.input))
        for name in STATE:
            setattr(self, f"xhat_{name}", 0.0)
            self.register_variable(Real(f"xhat_{name}", causality=Fmi2Causality.input))
        for i in range(1, 5):
            setattr(self, f"F{i}", 0.0)
            self.register_variable(Real(f"F{i}", causality=Fmi2Causality.output))
        self.pd = PD()

    def exit_initialization_mode(self):
        self.pd.setup({"params": {name: getattr(self, name) for name in AIRFRAME}})

    def do_step(self, current_time, step_size):
        g = lambda n: getattr(self, f"ref_{n}")
        r = {
            "attitude": [g("phi"), g("theta"), g("psi")],
            "altitude": g("altitude"),
            "position": [g("north"), g("east")] if g("position_valid") else None,
            "acceleration": [g("accel_north"), g("accel_east")] if g("acceleration_valid") else None,
            "velocity": [g("vel_north"), g("vel_east"), g("vel_up")] if g("velocity_valid") else None,
        }
        x = [getattr(self, f"xhat_{n}") for n in STATE]
        for i, f in enumerate(self.pd.control(r, x)):
            setattr(self, f"F{i + 1}", f)
        return True
