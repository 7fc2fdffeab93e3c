"""Components written in Python, as a user writes them from docs/python.md (the tests fly them in
process and serve them over zenoh)."""
import math


class PD:
    """Position PD -> tilt -> attitude PD, altitude PD, and its own mixer for the rotor layout of
    docs/plant.md (tau_phi = l (F2 - F4), tau_theta = l (F3 - F1), tau_psi = c (-F1 + F2 - F3 + F4))."""

    def setup(self, setup):
        self.P, self.h = setup["params"], setup["period"]

    def control(self, r, x):
        P = self.P
        m, g, l, c, fmax = P["mass"], P["gravity"], P["arm_length"], P["yaw_coefficient"], P["max_thrust"]
        phi, theta, psi, p, q, rr = x[6:12]
        u, v, w = x[3:6]
        # Body velocity to north, east, down (ZYX Euler angles).
        sf, cf, st, ct, sp, cp = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta), math.sin(psi), math.cos(psi)
        vn = ct * cp * u + (sf * st * cp - cf * sp) * v + (cf * st * cp + sf * sp) * w
        ve = ct * sp * u + (sf * st * sp + cf * cp) * v + (cf * st * sp - sf * cp) * w
        vd = -st * u + sf * ct * v + cf * ct * w
        att = list(r["attitude"])
        if r.get("position") is not None:
            ref_v = r.get("velocity") or [0.0, 0.0, 0.0]
            ff = r.get("acceleration") or [0.0, 0.0]
            a_n = 2.25 * (r["position"][0] - x[0]) + 3.0 * (ref_v[0] - vn) + ff[0]
            a_e = 2.25 * (r["position"][1] - x[1]) + 3.0 * (ref_v[1] - ve) + ff[1]
            fwd, right = a_n * cp + a_e * sp, -a_n * sp + a_e * cp
            lim = math.radians(20)
            att[1] = max(-lim, min(lim, math.atan(-fwd / g)))
            att[0] = max(-lim, min(lim, math.atan(right / g)))
        climb_ref = (r.get("velocity") or [0.0, 0.0, 0.0])[2]
        wrap = math.atan2(math.sin(att[2] - psi), math.cos(att[2] - psi))
        t_phi = P["ixx"] * (15.0**2 * (att[0] - phi) - 2 * 0.8 * 15.0 * p)
        t_theta = P["iyy"] * (15.0**2 * (att[1] - theta) - 2 * 0.8 * 15.0 * q)
        t_psi = P["izz"] * (2.0**2 * wrap - 2 * 0.9 * 2.0 * rr)
        tilt = max(0.5, cf * ct)
        total = m * (g + 4.0 * (r["altitude"] + x[2]) + 3.0 * (climb_ref + vd)) / tilt
        # Roll, pitch and collective first; the yaw gets the room left (its authority is tiny:
        # c is a few 1e-5 m), as the Rust mixer does.
        base = [
            total / 4 - t_theta / (2 * l),
            total / 4 + t_phi / (2 * l),
            total / 4 + t_theta / (2 * l),
            total / 4 - t_phi / (2 * l),
        ]
        room = max(0.0, min(min(base), fmax - max(base)))
        yaw = max(-room, min(room, t_psi / (4 * c)))
        f = [base[0] - yaw, base[1] + yaw, base[2] - yaw, base[3] + yaw]
        clipped = [max(0.0, min(fmax, fi)) for fi in f]
        return clipped, {"wrench": [t_phi, t_theta, t_psi, total], "attitude_ref": att, "saturated": clipped != f}


class Hold:
    """The raw sensors, each group's last value held on dropout (what `--estimator none` does)."""

    def setup(self, setup):
        self.x = list(setup["initial_state"])
        self.x[3:6] = [0.0, 0.0, 0.0]  # no sensor measures the body velocity
        self.x0 = list(self.x)

    def reset(self):
        self.x = list(self.x0)

    def estimate(self, y, applied_thrust):
        if y["attitude"] is not None:
            self.x[6:9] = y["attitude"]
        if y["rates"] is not None:
            self.x[9:12] = y["rates"]
        if y["position"] is not None:
            self.x[0:3] = y["position"]
        if y["altitude"] is not None:
            self.x[2] = -y["altitude"]
        return list(self.x)
