"""Time integrators behind one interface (in the spirit of ``scipy.integrate.OdeSolver``).

A *system* provides ``n_q``, ``solve(t, q, v) -> (a, powers)`` (accelerations and
the rates of the work integrals) and ``rhs(t, y)`` for the first-order state
``y = [q, v, W]``.  An :class:`Integrator` advances ``y`` from ``t`` to ``t + h``
with the inputs held over the step; it keeps whatever memory it needs (the
generalised-alpha accelerations and iteration matrix) and exposes it through
``get_memory``/``set_memory`` so a step can be undone exactly.  A failed step
raises :class:`StepFailure` and changes neither ``y`` nor the memory.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy.integrate import solve_ivp


class StepFailure(RuntimeError):
    """A step could not be taken (Newton failure, non-finite state, energy blow-up...)."""


def _check_finite(y, what):
    if not np.all(np.isfinite(y)):
        raise StepFailure(f"non-finite {what}")


class Integrator:
    """Common interface: ``reset(t, y)``, ``step(t, y, h) -> y_new``, memory get/set."""

    name = "base"

    def __init__(self, system, **options):
        self.system = system
        self.n_q = system.n_q
        self.n_eval = 0

    def reset(self, t, y):
        """Initialise the memory at the state ``y`` (after a discontinuity or at t = 0)."""

    def step(self, t, y, h):  # pragma: no cover - interface
        raise NotImplementedError

    def get_memory(self):
        return {}

    def set_memory(self, memory):
        pass

    def prescribe(self, index, acceleration):
        """Coordinate ``index`` moves with a known acceleration from now on (kinematic drive)."""

    def _rhs(self, t, y):
        self.n_eval += 1
        return self.system.rhs(t, y)


class RK4(Integrator):
    """Classical explicit Runge-Kutta of order 4, fixed step."""

    name = "rk4"

    def step(self, t, y, h):
        k1 = self._rhs(t, y)
        k2 = self._rhs(t + h / 2, y + h / 2 * k1)
        k3 = self._rhs(t + h / 2, y + h / 2 * k2)
        k4 = self._rhs(t + h, y + h * k3)
        y_new = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        _check_finite(y_new, f"state after the RK4 step (h = {h:.3g} s beyond the explicit stability "
                             "limit? reduce max_step or use generalized-alpha; a modal blade with "
                             "static_correction is stiff)")
        return y_new


class ScipyIVP(Integrator):
    """Adaptive reference: ``scipy.integrate.solve_ivp`` (Radau or DOP853) over each step."""

    def __init__(self, system, method="Radau", rtol=1e-6, atol=1e-9, **options):
        super().__init__(system)
        self.method, self.rtol, self.atol = method, rtol, atol
        self.name = method.lower()

    def step(self, t, y, h):
        with np.errstate(all="ignore"):
            try:
                sol = solve_ivp(self._rhs, (t, t + h), y, method=self.method, rtol=self.rtol,
                                atol=self.atol)
            except (np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:
                raise StepFailure(f"{self.method} failed: {exc}") from None
        if not sol.success:
            raise StepFailure(f"{self.method} failed: {sol.message}")
        y_new = sol.y[:, -1]
        _check_finite(y_new, f"state after the {self.method} step")
        return y_new


class GeneralizedAlpha(Integrator):
    """Implicit generalised-alpha (Chung & Hulbert 1993, in the Arnold & Bruls 2007 form).

    With the algorithmic acceleration ``ab``:

        (1 - am) ab_{n+1} + am ab_n = (1 - af) a_{n+1} + af a_n
        q_{n+1} = q_n + h v_n + h^2 (1/2 - b) ab_n + h^2 b ab_{n+1}
        v_{n+1} = v_n + h (1 - g) ab_n + h g ab_{n+1}

    and ``a_{n+1} = f(t_{n+1}, q_{n+1}, v_{n+1})`` solved by modified Newton on
    ``a_{n+1}`` with the iteration matrix ``I - b' h^2 df/dq - g' h df/dv``
    (finite-difference Jacobian, kept while Newton converges quickly).
    ``rho_inf`` sets am = (2 rho - 1)/(rho + 1), af = rho/(rho + 1),
    g = 1/2 + af - am, b = (g + 1/2)^2 / 4: second order, unconditionally stable,
    high-frequency dissipation controlled by rho_inf.  Work integrals: trapezoidal rule.
    """

    name = "generalized-alpha"

    def __init__(self, system, rho_inf=0.8, newton_tol=1e-6, atol=1e-8, max_iter=12, **options):
        super().__init__(system)
        r = float(rho_inf)
        self.am = (2 * r - 1) / (r + 1)
        self.af = r / (r + 1)
        self.gamma = 0.5 + self.af - self.am
        self.beta = 0.25 * (self.gamma + 0.5) ** 2
        self.newton_tol, self.atol, self.max_iter = newton_tol, atol, max_iter
        self.memory = None
        self.jac = None        # (f_q, f_v)
        self.lu = None
        self.lu_h = None
        self.n_jac = 0
        self._stale = False

    def reset(self, t, y):
        n = self.n_q
        a, powers = self._solve(t, y[:n], y[n:2 * n])
        _check_finite(a, "initial acceleration")
        self.memory = dict(a=a, ab=a.copy(), powers=powers, a_prev=a.copy(), h_prev=np.array(0.0))

    def _solve(self, t, q, v):
        self.n_eval += 1
        return self.system.solve(t, q, v)

    def prescribe(self, index, acceleration):
        """Align the algorithmic acceleration with a prescribed one, so a constant prescribed
        acceleration is integrated exactly (no lag from the previous step's value)."""
        if self.memory is not None:
            for key in ("a", "ab"):
                self.memory[key] = self.memory[key].copy()
                self.memory[key][index] = acceleration

    def get_memory(self):
        mem = {k: v.copy() for k, v in self.memory.items()} if self.memory else {}
        if self.jac is not None:
            mem["f_q"], mem["f_v"] = self.jac[0].copy(), self.jac[1].copy()
            mem["lu_h"] = np.array(self.lu_h)
            mem["stale"] = np.array(self._stale)
        return mem

    def set_memory(self, memory):
        memory = dict(memory)
        f_q, f_v = memory.pop("f_q", None), memory.pop("f_v", None)
        lu_h = memory.pop("lu_h", None)
        self._stale = bool(memory.pop("stale", False))
        self.memory = {k: np.array(v) for k, v in memory.items()} if memory else None
        if f_q is not None:
            self.jac = (np.array(f_q), np.array(f_v))
            self._factor(float(lu_h))
        else:
            self.jac = self.lu = self.lu_h = None

    def _jacobian(self, t, q, v, f0):
        """Forward-difference df/dq and df/dv at (t, q, v).

        When the system declares ``jacobian_groups`` (the rotor: one group per blade
        coordinate index, perturbed on every blade at once), each group costs two
        evaluations (q and q') and the entries coupling different blades (through the
        hub's reaction only) are dropped: a cheaper iteration matrix for modified Newton.
        """
        n = self.n_q
        groups = getattr(self.system, "jacobian_groups", None)
        if groups is None:
            groups = [np.array([j]) for j in range(n)]
        owner = getattr(self.system, "jacobian_owner", None)
        f_q = np.zeros((n, n))
        f_v = np.zeros((n, n))
        for cols in groups:  # set-up of the iteration matrix, not the right-hand side
            for wrt_q, out in ((True, f_q), (False, f_v)):
                base = q if wrt_q else v
                d = 1e-7 * np.maximum(1.0, np.abs(base[cols]))
                pert = base.copy()
                pert[cols] += d
                f = self._solve(t, pert, v)[0] if wrt_q else self._solve(t, q, pert)[0]
                df = f - f0
                if cols.size == 1:
                    out[:, cols[0]] = df / d[0]
                else:
                    # rows of blade k respond to the perturbation of blade k's coordinate
                    for c, r, dc in zip(cols, owner(cols), d):
                        out[r, c] = df[r] / dc
        self.n_jac += 1
        self.jac = (f_q, f_v)

    def _factor(self, h):
        c = (1 - self.af) / (1 - self.am)
        f_q, f_v = self.jac
        S = np.eye(self.n_q) - self.beta * h * h * c * f_q - self.gamma * h * c * f_v
        self.lu = scipy.linalg.lu_factor(S, check_finite=False)
        self.lu_h = h

    def step(self, t, y, h):
        if self.memory is None:
            self.reset(t, y)
        n = self.n_q
        q, v, W = y[:n], y[n:2 * n], y[2 * n:]
        a_n, ab_n, P_n = self.memory["a"], self.memory["ab"], self.memory["powers"]
        am, af, g, b = self.am, self.af, self.gamma, self.beta
        q_pred = q + h * v + h * h * (0.5 - b) * ab_n
        v_pred = v + h * (1 - g) * ab_n
        t1 = t + h
        with np.errstate(all="ignore"):
            # attempts: the kept iteration matrix; a fresh one at the start of the step;
            # a fresh one at the last iterate of the previous attempt
            jac_point = (t, q, v)
            for attempt in range(3):
                if attempt == 0 and (self.jac is None or self._stale):
                    attempt = 1
                    self._stale = False
                if attempt > 0:
                    tj, qj, vj = jac_point
                    a_lin, _ = self._solve(tj, qj, vj)
                    if not np.all(np.isfinite(a_lin)):
                        raise StepFailure("non-finite acceleration while forming the Jacobian")
                    self._jacobian(tj, qj, vj, a_lin)
                    self._factor(h)
                elif self.lu_h != h:
                    self._factor(h)
                # predictor: linear extrapolation of the acceleration over the last step
                h_prev = float(self.memory.get("h_prev", 0.0))
                a_guess = (a_n + (h / h_prev) * (a_n - self.memory["a_prev"]) if h_prev > 0 and attempt == 0
                           else a_n)
                result, last = self._newton(t1, q_pred, v_pred, a_n, ab_n, h, a_guess)
                if result is not None:
                    break
                if attempt >= 1:
                    if last is None:
                        break
                    jac_point = (t1,) + last
            if result is None:
                raise StepFailure(f"generalized-alpha: Newton did not converge at t = {t1:.6g} s "
                                  f"(h = {h:.3g} s)")
        a1, ab1, q1, v1, P1 = result
        W1 = W + 0.5 * h * (P_n + P1)
        y_new = np.concatenate([q1, v1, W1])
        _check_finite(y_new, "state after the generalized-alpha step")
        self.memory = dict(a=a1, ab=ab1, powers=P1, a_prev=a_n.copy(), h_prev=np.array(h))
        return y_new

    def _newton(self, t1, q_pred, v_pred, a_n, ab_n, h, a_guess):
        """Modified Newton on a_{n+1}; returns (solution or None, last finite (q, v) iterate).

        Converged when the update moves every coordinate by less than
        ``atol + newton_tol |q|`` and every rate by less than ``atol/h + newton_tol |v|``
        (a displacement test: stiff, overdamped directions with large but
        inconsequential accelerations do not hold the iteration up).
        """
        am, af, g, b = self.am, self.af, self.gamma, self.beta
        c = (1 - af) / (1 - am)
        cq, cv = h * h * b * c, h * g * c

        def update(a1):  # algorithmic acceleration, coordinates and rates at a_{n+1} = a1
            ab1 = ((1 - af) * a1 + af * a_n - am * ab_n) / (1 - am)
            return ab1, q_pred + h * h * b * ab1, v_pred + h * g * ab1

        a1 = a_guess.copy()
        last = None
        previous = np.inf
        for it in range(self.max_iter):
            ab1, q1, v1 = update(a1)
            f, P1 = self._solve(t1, q1, v1)
            res = a1 - f
            if not np.all(np.isfinite(res)):
                return None, last
            last = (q1, v1)
            da = scipy.linalg.lu_solve(self.lu, res, check_finite=False)
            a1 = a1 - da
            size = max(np.max(np.abs(cq * da) / (self.atol + self.newton_tol * np.abs(q1))),
                       np.max(np.abs(cv * da) / (self.atol / h + self.newton_tol * np.abs(v1))))
            # converged, or stagnating at round-off level (stiff FE: the residual is noisy)
            stagnant = it >= 2 and size > 0.5 * previous and size <= 1e3
            previous = size
            if size <= 1.0 or stagnant:
                # slow convergence: the iteration matrix is out of date, refresh next step
                self._stale = it >= 6
                # the powers are those of the last evaluation: a changed by less than
                # the Newton tolerance since
                return (a1,) + update(a1) + (P1,), last
        return None, last


def make_integrator(name, system, rho_inf=0.8, rtol=1e-6, atol=1e-9):
    """Integrator by its parameter name: 'generalized-alpha', 'rk4', 'radau', 'dop853'."""
    if name == "generalized-alpha":
        return GeneralizedAlpha(system, rho_inf=rho_inf)
    if name == "rk4":
        return RK4(system)
    if name == "radau":
        return ScipyIVP(system, "Radau", rtol=rtol, atol=atol)
    if name == "dop853":
        return ScipyIVP(system, "DOP853", rtol=rtol, atol=atol)
    raise ValueError(f"unknown integrator {name!r}")
