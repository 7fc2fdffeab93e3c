"""A pythonfmu controller that fails on purpose at t >= 0.5 s, the way `fault` says: 1 its do_step
returns False (fmi2Error), 2 it answers NaN, 3 it never returns (a hang). Before that it holds the
hover trim of the paper's airframe. Built by python/tests/test_pythonfmu.py."""
import math
import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class Faulty(Fmi2Slave):
    description = "A controller that fails on purpose (fault: 1 error, 2 NaN, 3 hang) from t = 0.5 s"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fault = 0
        self.register_variable(Integer("fault", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.x_z = 0.0
        self.register_variable(Real("x_z", causality=Fmi2Causality.input))
        for i in range(1, 5):
            setattr(self, f"F{i}", 0.8 * 9.81 / 4)
            self.register_variable(Real(f"F{i}", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        if current_time >= 0.5:
            if self.fault == 1:
                return False
            if self.fault == 2:
                self.F3 = math.nan
            if self.fault == 3:
                while True:
                    time.sleep(1)
        return True
