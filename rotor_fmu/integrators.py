"""Time integrators behind one interface (in the spirit of ``scipy.integrate.OdeSolver``).

A *system* (the rotor model) provides

* ``n_q`` and ``solve(t, q, v) -> (a, powers)``: accelerations and the rates of the
  work integrals; ``rhs(t, y)`` for the first-order state ``y = [q, v, W]``;
* ``coordinate_size`` (n_q,): the physical displacement [m] that a unit change of each
  coordinate produces at most (hinge angle: the blade length; hub angle: the radius),
  so that tolerances are stated in metres of blade motion, the same for every
  coordinate and every fidelity; ``cyclic`` (n_q,) bool: coordinates that grow without
  bound (the hub angle), held to the absolute tolerance only; ``rate_scale`` [1/s];
* optionally ``jacobian_groups``/``jacobian_owner`` (a coloring of the Jacobian).

An :class:`Integrator` advances ``y`` over one communication interval with the inputs
held (:meth:`Integrator.advance`), taking whatever internal steps it needs no longer
than ``max_step``.  It keeps its memory (generalized-alpha's accelerations, its
iteration matrix, the step size it proposes next) and exposes it through
``get_memory``/``set_memory`` so a step can be undone exactly.  The inputs are
constant over an interval and may jump between intervals: :meth:`Integrator.reset`
restarts the memory at the current state, and the caller does so at every jump.  A
failed interval raises :class:`StepFailure` with the reason and changes neither ``y``
nor the memory.
"""
from __future__ import annotations

import math

import numpy as np

# scipy is imported where it is used: the compiled backend starts without it


class StepFailure(RuntimeError):
    """A step could not be taken (Newton failure, step size too small, non-finite state, blow-up)."""


def _check_finite(y, what):
    if not np.isfinite(y).all():
        raise StepFailure(f"non-finite {what}")


def _intervals(span, h):
    """Number and size of equal steps no longer than ``h`` that cover ``span`` exactly."""
    n = max(1, math.ceil(span / h - 1e-9))
    return n, span / n


class Integrator:
    """Common interface: ``reset(t, y)``, ``advance(t, y, h) -> y_new``, memory get/set.

    ``rtol`` (relative, per coordinate) and ``atol`` (blade motion as a fraction of the
    system's ``length_scale``) are the local error tolerances of the adaptive methods;
    ``max_step`` bounds every internal step.
    """

    name = "base"
    adaptive = False

    def __init__(self, system, max_step=np.inf, rtol=1e-6, atol=1e-6, **options):
        self.system = system
        self.n_q = system.n_q
        self.max_step = float(max_step)
        self.rtol, self.atol = float(rtol), float(atol)
        size = np.asarray(getattr(system, "coordinate_size", np.ones(self.n_q)), float)
        length = float(getattr(system, "length_scale", 1.0))
        #: absolute tolerance per coordinate, in the coordinate's own units: atol blade
        #: lengths of motion
        self.atol_q = self.atol * length / size
        #: coordinate change that moves the blade by one blade length (Jacobian steps)
        self.typical_q = length / size
        self.cyclic = np.asarray(getattr(system, "cyclic", np.zeros(self.n_q, bool)), bool)
        self.rate_scale = float(getattr(system, "rate_scale", 1.0))
        self.n_eval = 0
        self.n_steps = 0
        self.n_rejected = 0

    def reset(self, t, y):
        """Initialise the memory at the state ``y`` (at t = 0 or after a jump of the inputs)."""

    def advance(self, t, y, h):  # pragma: no cover - interface
        """State at ``t + h`` from the state ``y`` at ``t`` (inputs held); StepFailure on failure."""
        raise NotImplementedError

    def get_memory(self):
        return {}

    def set_memory(self, memory):
        pass

    def save_memory(self):
        """An opaque copy of the memory for :meth:`restore_memory` (the undo of a failed
        communication step); by default :meth:`get_memory`."""
        return self.get_memory()

    def restore_memory(self, saved):
        """Put back what :meth:`save_memory` returned: the integrator continues exactly as
        from the moment of the save."""
        self.set_memory(saved)

    def _rhs(self, t, y):
        self.n_eval += 1
        return self.system.rhs(t, y)

    def error_scale(self, q_old, q_new):
        """Per-coordinate error scale atol_i + rtol max(|q_old|, |q_new|) (absolute only if cyclic)."""
        mag = np.maximum(np.abs(q_old), np.abs(q_new))
        return self.atol_q + self.rtol * np.where(self.cyclic, 0.0, mag)


class RK4(Integrator):
    """Classical explicit Runge-Kutta of order 4, fixed steps of at most ``max_step``.

    No error control: its accuracy is the user's choice of ``max_step``, and its
    stability needs h |lambda_max| < 2.8; an unstable run ends in a StepFailure
    (non-finite state or the Simulator's energy guard).  The work integrals: the
    trapezoidal rule on the powers at the step ends (see :class:`ScipyIVP`).
    """

    name = "rk4"

    def advance(self, t, y, h):
        n_q = self.n_q
        n, hs = _intervals(h, self.max_step)
        x, W = y[:2 * n_q], y[2 * n_q:].copy()
        k1, P0 = self._rates(t, x)
        for i in range(n):
            ti = t + i * hs
            k2, _ = self._rates(ti + hs / 2, x + hs / 2 * k1)
            k3, _ = self._rates(ti + hs / 2, x + hs / 2 * k2)
            k4, _ = self._rates(ti + hs, x + hs * k3)
            x = x + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            self.n_steps += 1
            _check_finite(x, f"state after the RK4 step at t = {ti + hs:.6g} s (h = {hs:.3g} s beyond "
                             "the explicit stability limit? reduce max_step or use generalized-alpha; "
                             "a modal blade with static corrections is stiff)")
            # the next step's first stage, whose powers close this step's work integrals
            k1, P1 = self._rates(ti + hs, x)
            W = W + 0.5 * hs * (P0 + P1)
            P0 = P1
        return np.concatenate([x, W])

    def _rates(self, t, x):
        """(q', q'') and the powers at (t, x)."""
        n = self.n_q
        self.n_eval += 1
        a, P = self.system.solve(t, x[:n], x[n:])
        return np.concatenate([x[n:], a]), P


class ScipyIVP(Integrator):
    """Adaptive references: scipy's ``Radau`` (implicit, order 5) or ``DOP853`` (explicit, order 8).

    One continuous solve per communication interval, started with the step size the
    previous interval ended with.  Tolerances per component: ``rtol``; ``atol`` turned
    into coordinate units, times ``rate_scale`` for the rates.  Radau uses the
    model's colored Jacobian.

    The work integrals are not states of the solver: they are the trapezoidal rule on
    the powers at the ends of its accepted steps (the solvers evaluate there anyway).
    Powers are quadratic in the rates, and an explicit method near its stability limit
    has accurate states but wild stage values of the stiff components, so integrating
    the powers over the stages would bias the work and the energy guard would see a
    residual that is not there.
    """

    adaptive = True
    #: steps (accepted and rejected) one integrator may take over its life; None: no limit.  Past it
    #: a StepFailure says so (the benchmark caps the cost of its scipy references with it)
    max_steps = None
    #: steps one communication interval may take: past it a StepFailure (fmi2Discard in the FMU, the
    #: state as it was), so that an explicit method on a stiff blade cannot hold a caller for
    #: minutes on one step (DOP853 on the corrected modal paper blade: ~4e4 steps per scene second)
    max_steps_per_interval = 100_000

    def __init__(self, system, method="Radau", **options):
        super().__init__(system, **options)
        self.method = method
        self.name = method.lower()
        self.first_step = None
        self._last = None       # (t, x, powers) of the latest evaluation

    def reset(self, t, y):
        self.first_step = None

    def get_memory(self):
        return {} if self.first_step is None else {"first_step": np.array(self.first_step)}

    def set_memory(self, memory):
        self.first_step = float(memory["first_step"]) if "first_step" in memory else None

    def _fun(self, t, x):
        n = self.n_q
        self.n_eval += 1
        a, P = self.system.solve(t, x[:n], x[n:])
        self._last = (t, x.copy(), P)
        return np.concatenate([x[n:], a])

    def _powers_at(self, t, x):
        last = self._last
        if last is not None and last[0] == t and np.array_equal(last[1], x):
            return last[2]
        n = self.n_q
        self.n_eval += 1
        return self.system.solve(t, x[:n], x[n:])[1]

    def _jacobian(self, t, x):
        n = self.n_q
        q, v = x[:n], x[n:2 * n]
        a, _ = self.system.solve(t, q, v)
        f_q, f_v = colored_jacobian(self, t, q, v, a)
        J = np.zeros((2 * n, 2 * n))
        J[:n, n:] = np.eye(n)
        J[n:, :n], J[n:, n:] = f_q, f_v
        return J

    def advance(self, t, y, h):
        from scipy.integrate import DOP853, Radau
        cls = Radau if self.method == "Radau" else DOP853
        n = self.n_q
        x, W = y[:2 * n], y[2 * n:].copy()
        kwargs = dict(rtol=self.rtol, atol=np.concatenate([self.atol_q, self.atol_q * self.rate_scale]),
                      max_step=self.max_step)
        if self.first_step is not None:
            kwargs["first_step"] = min(self.first_step, h)
        if cls is Radau:
            kwargs["jac"] = self._jacobian
        with np.errstate(all="ignore"):
            try:
                P0 = self._powers_at(t, x)
                solver = cls(self._fun, t, x, t + h, **kwargs)
                t0 = t
                steps_here = 0
                while solver.status == "running":
                    message = solver.step()
                    self.n_steps += 1
                    steps_here += 1
                    if steps_here > self.max_steps_per_interval:
                        raise StepFailure(f"{self.method}: {self.max_steps_per_interval} steps in the interval "
                                          f"[{t:.6g}, {t + h:.6g}] s without reaching its end (at t = {solver.t:.6g} s:"
                                          " the problem is stiff for this method; generalized-alpha or radau-iia "
                                          "handle it)")
                    if self.max_steps is not None and self.n_steps > self.max_steps:
                        raise StepFailure(f"{self.method}: step budget of {self.max_steps} steps exhausted at "
                                          f"t = {solver.t:.6g} s (mean step {solver.t / self.n_steps:.3g} s: "
                                          "the problem is stiff for it)")
                    if solver.status == "failed":
                        raise StepFailure(f"{self.method} failed at t = {solver.t:.6g} s: {message}")
                    P1 = self._powers_at(solver.t, solver.y)
                    W = W + 0.5 * (solver.t - t0) * (P0 + P1)
                    t0, P0 = solver.t, P1
            except (np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:
                raise StepFailure(f"{self.method} failed: {exc}") from None
        y_new = np.concatenate([solver.y, W])
        _check_finite(y_new, f"state after the {self.method} step")
        if solver.step_size is not None and solver.step_size > 0:
            self.first_step = float(solver.step_size)
        return y_new


def colored_jacobian(integ, t, q, v, f0):
    """Forward-difference df/dq and df/dv at (t, q, v), steps scaled per coordinate.

    When the system declares ``jacobian_groups`` (the rotor: one group per blade
    coordinate index, perturbed on every blade at once), each group costs two
    evaluations (q and q') and the entries coupling different blades (through the
    hub's reaction only) are dropped: a cheaper iteration matrix for modified Newton.
    The step of coordinate i is 1e-7 max(|q_i|, typical_i) with typical_i the
    coordinate change that moves the blade by one blade length (rates: times
    ``rate_scale``), so tiny or huge coordinates are perturbed alike.
    """
    system = integ.system
    n = integ.n_q
    groups = getattr(system, "jacobian_groups", None)
    if groups is None:
        groups = [np.array([j]) for j in range(n)]
    owner = getattr(system, "jacobian_owner", None)
    typical = integ.typical_q
    f_q = np.zeros((n, n))
    f_v = np.zeros((n, n))
    for cols in groups:  # set-up of the iteration matrix, not the right-hand side
        for wrt_q, out in ((True, f_q), (False, f_v)):
            base = q if wrt_q else v
            ref = typical[cols] if wrt_q else typical[cols] * integ.rate_scale
            d = 1e-7 * np.maximum(np.abs(base[cols]), ref)
            pert = base.copy()
            pert[cols] += d
            d = pert[cols] - base[cols]          # the step actually taken (round-off)
            integ.n_eval += 1
            f = system.solve(t, pert, v)[0] if wrt_q else system.solve(t, q, pert)[0]
            df = f - f0
            if cols.size == 1:
                out[:, cols[0]] = df / d[0]
            else:
                # rows of blade k respond to the perturbation of blade k's coordinate
                for c, r, dc in zip(cols, owner(cols), d):
                    out[r, c] = df[r] / dc
    return f_q, f_v


class GeneralizedAlpha(Integrator):
    """Implicit generalized-alpha (Chung & Hulbert 1993, in the Arnold & Bruls 2007 form)
    with local error control.

    With the algorithmic acceleration ``ab``:

        (1 - am) ab_{n+1} + am ab_n = (1 - af) a_{n+1} + af a_n
        q_{n+1} = q_n + h v_n + h^2 (1/2 - b) ab_n + h^2 b ab_{n+1}
        v_{n+1} = v_n + h (1 - g) ab_n + h g ab_{n+1}

    and ``a_{n+1} = f(t_{n+1}, q_{n+1}, v_{n+1})`` solved by modified Newton on
    ``a_{n+1}`` with the iteration matrix ``S = I - b' h^2 df/dq - g' h df/dv``
    (b' = b c, g' = g c, c = (1 - af)/(1 - am); finite-difference Jacobian, kept while
    Newton converges fast and the rotor speed stays within 10 % of max(|the speed it was formed
    at|, rate_scale): :meth:`_jacobian_stale`).  ``rho_inf`` sets am = (2 rho - 1)/(rho + 1),
    af = rho/(rho + 1), g = 1/2 + af - am, b = (g + 1/2)^2 / 4: second order,
    unconditionally stable, high-frequency dissipation set by rho_inf.  Work
    integrals: trapezoidal rule.

    Newton converges or fails: it stops when the predicted distance to the solution,
    theta/(1 - theta) |dq|, is below ``newton_kappa`` in the error norm (theta the
    observed contraction), and fails on divergence, a non-finite residual or
    ``max_iter`` iterations.  Its first iterate is accepted without a second evaluation when
    the contraction the same iteration matrix showed on an earlier step, theta_p (floored at
    ``THETA_FLOOR``), predicts it within ``FIRST_ITERATE_SHARE`` of the local error of the last
    step: theta_p/(1 - theta_p) |dq| <= FIRST_ITERATE_SHARE min(1, err_prev), so that the Newton
    error stays a small share of the discretisation error the step makes anyway (a share of
    the tolerance instead, as Hairer & Wanner's Radau5 accepts with FACCON, let it add up over
    the long runs whose local errors are far below the tolerance: Kane's spin-up).  theta_p is the
    first iteration's contraction of the last step that iterated twice, forgotten whenever the
    iteration matrix is formed or factorised again, and with the memory, and not trusted once the rotor
    speed has moved by ``FIRST_ITERATE_SPEED_BAND`` from the Jacobian's; the rule is off for systems
    whose forces follow the rates (``forces_follow_rates``: the quasi-steady strip loads, the
    constrained formulation; docs/model.md).  A failure is retried with a
    fresh iteration matrix, then with half the step (at most ``max_halvings`` times in a row); then
    StepFailure.
    Never is an unconverged iterate accepted.

    Local error: the leading displacement error of the method is
    C h^3 q''' with C = b + (am - af)/2 - 1/6 (ab lags the true acceleration by
    (am - af) h); it is estimated as C h^2 S^-1 (ab_{n+1} - ab_n), the iteration matrix
    filtering the stiff components that the method damps on purpose (as Hairer &
    Wanner do for Radau5).  A step whose error exceeds the tolerance
    (:meth:`Integrator.error_scale`, max norm) is rejected and retried shorter (at most
    ``max_rejections`` times in a row); the next step size follows h (0.9/err)^(1/3),
    bounded by ``max_step``.
    """

    name = "generalized-alpha"
    adaptive = True

    #: Newton's first iterate is accepted if the last contraction predicts it within this share of
    #: the last step's local error (in the error norm)
    FIRST_ITERATE_SHARE = 0.02
    #: the contraction trusted for that prediction is at least this
    THETA_FLOOR = 0.01
    #: and the rule holds only while the rotor speed is within this share of max(|the speed the Jacobian
    #: was formed at|, rate_scale): as the speed moves away the contraction grows from step to step, and
    #: the last step's no longer predicts this one's (a torque-driven spin-up: Newton errors up to 0.6 of
    #: the step's local error where the rule promised 0.02, the tip 0.31 % off a tight run instead of 0.14 %)
    FIRST_ITERATE_SPEED_BAND = 0.01

    def __init__(self, system, rho_inf=0.8, newton_kappa=0.03, max_iter=10, max_halvings=12,
                 max_rejections=20, **options):
        super().__init__(system, **options)
        self.am, self.af, self.gamma, self.beta = generalized_alpha_coefficients(rho_inf)
        # the first-iterate rule bounds the coordinates' Newton error; the rates' is gamma/(beta h) times
        # larger and not bounded by it (6-170 times the rule's limit on the paper and hover scenes).  Forces
        # that follow the rates (the system's forces_follow_rates) turn it into force errors: the
        # quasi-steady strip loads (hover-aero's FE 20 blade ran 1.3 % off in thrust with the rule, 0.25 %
        # between its FE 10 and 20) and the constrained formulation's Baumgarte terms (the paper scene's FE
        # blade: 4368 evaluations instead of 4023, tip 0.43 % instead of 0.34 %).  Off for those.
        self.first_share = 0.0 if getattr(system, "forces_follow_rates", False) else self.FIRST_ITERATE_SHARE
        self.error_constant = self.beta + 0.5 * (self.am - self.af) - 1.0 / 6.0
        self.newton_kappa, self.max_iter = newton_kappa, max_iter
        self.max_halvings, self.max_rejections = max_halvings, max_rejections
        self.memory = None
        self.jac = None        # (f_q, f_v)
        self.lu = None
        self.lu_h = None
        self.n_jac = 0
        self._jac_fresh = False   # computed at the start of the current step
        self._jac_speed = math.nan   # the rotor speed the Jacobian was formed at (nan: not known)

    # ------------------------------------------------------------------ memory
    def reset(self, t, y):
        n = self.n_q
        a, powers = self._solve(t, y[:n], y[n:2 * n])
        _check_finite(a, "acceleration at the start of the interval")
        h_next = self.memory["h_next"] if self.memory is not None else np.array(self.max_step)
        self.memory = dict(a=a, ab=a.copy(), powers=powers, a_prev=a.copy(), h_prev=np.array(0.0),
                           h_next=np.array(h_next), theta=np.array(math.nan), err=np.array(math.nan))

    def _solve(self, t, q, v):
        self.n_eval += 1
        return self.system.solve(t, q, v)

    def get_memory(self):
        mem = {k: v.copy() for k, v in self.memory.items()} if self.memory else {}
        if self.jac is not None:
            mem["f_q"], mem["f_v"] = self.jac[0].copy(), self.jac[1].copy()
            mem["lu_h"] = np.array(self.lu_h)
            mem["jac_speed"] = np.array(self._jac_speed)
        return mem

    def set_memory(self, memory):
        memory = dict(memory)
        f_q, f_v = memory.pop("f_q", None), memory.pop("f_v", None)
        lu_h = memory.pop("lu_h", None)
        jac_speed = memory.pop("jac_speed", None)
        self.memory = {k: np.array(v) for k, v in memory.items()} if memory else None
        if self.memory is not None:      # a memory from before the first-iterate rule: nothing known
            self.memory.setdefault("theta", np.array(math.nan))
            self.memory.setdefault("err", np.array(math.nan))
        if f_q is not None:
            self.jac = (np.array(f_q), np.array(f_v))
            self._factor(float(lu_h))
            self._jac_speed = float(jac_speed) if jac_speed is not None else math.nan
        else:
            self.jac = self.lu = self.lu_h = None
        self._jac_fresh = False

    # ------------------------------------------------------------------ linear algebra
    def _jacobian(self, t, q, v):
        a, _ = self._solve(t, q, v)
        if not np.all(np.isfinite(a)):
            raise StepFailure(f"non-finite acceleration at t = {t:.6g} s while forming the Jacobian")
        self.jac = colored_jacobian(self, t, q, v, a)
        self.n_jac += 1
        self._jac_fresh = True
        self._jac_speed = float(v[0])

    #: the Jacobian is formed again once the rotor speed has moved by this share of
    #: max(|speed it was formed at|, rate_scale)
    JACOBIAN_SPEED_CHANGE = 0.1

    def _jacobian_stale(self, speed):
        """Whether the Jacobian was formed at another rotor speed.  The iteration matrix of a blade
        depends on the speed (centrifugal stiffening ~ Omega^2, gyroscopic terms ~ Omega): one formed
        at rest contracts poorly on the spun-up blade, and the iterates Newton accepts then carry
        errors that add up over the steps (a torque-driven spin-up of the 12-element blade at
        rho_inf 0.9: 2.7 % off, the energy balance within 0.2 %).  A speed that is not known (nan:
        a Jacobian set from outside without it) is never stale."""
        return self._speed_moved(speed, self.JACOBIAN_SPEED_CHANGE)

    def _speed_moved(self, speed, share):
        """Whether the rotor speed is more than ``share`` of max(|the Jacobian's speed|, rate_scale) from
        the speed the Jacobian was formed at (never for a speed not known, nan)."""
        return abs(speed - self._jac_speed) > share * max(abs(self._jac_speed), self.rate_scale)

    #: the iteration matrix is factorised again for a step that differs from its own by more than this
    #: (relative): the equal sub-steps of a communication step, remaining / k, differ in their last bits
    STEP_CHANGE = 1e-9

    def _step_changed(self, h):
        """Whether ``h`` needs a new factorisation of S (formed with ``lu_h``).  S at h (1 + 1e-9) is
        the same iteration matrix for Newton's purposes; without the tolerance 4 of 5 factorisations
        of the paper scene were for sub-steps equal but for their last bits."""
        return not abs(h - self.lu_h) <= self.STEP_CHANGE * h

    def _factor(self, h):
        c = (1 - self.af) / (1 - self.am)
        f_q, f_v = self.jac
        S = np.eye(self.n_q) - self.beta * h * h * c * f_q - self.gamma * h * c * f_v
        import scipy.linalg
        self.lu = scipy.linalg.lu_factor(S, check_finite=False)
        self.lu_h = h

    # ------------------------------------------------------------------ stepping
    def advance(self, t, y, h):
        if self.memory is None:
            self.reset(t, y)
        start = self.memory
        try:
            return self._advance(t, y, h)
        except StepFailure:
            self.memory = start
            raise

    def _advance(self, t, y, h):
        t_end = t + h
        halvings = rejections = 0
        h_try = min(float(self.memory["h_next"]), self.max_step)
        with np.errstate(all="ignore"):
            while True:
                remaining = t_end - t
                if remaining <= 1e-12 * max(1.0, abs(t_end)):
                    break
                _, hs = _intervals(remaining, h_try)
                if halvings > self.max_halvings or rejections > self.max_rejections \
                        or hs < 1e-14 * max(1.0, abs(t)):
                    raise StepFailure(
                        f"generalized-alpha: no step at t = {t:.6g} s down to h = {hs:.3g} s "
                        f"({self._last_reason}); the solution changes faster than the tolerances "
                        "allow (rtol, atol) or the equations are singular")
                result = self._step(t, y, hs)
                if result[0] == "newton":
                    halvings += 1
                    h_try = 0.5 * hs
                    continue
                if result[0] == "error":
                    err = result[1]
                    self.n_rejected += 1
                    rejections += 1
                    h_try = hs * max(0.1, 0.9 * err ** (-1.0 / 3.0))
                    self._last_reason = f"local error {err:.3g} times the tolerance"
                    continue
                _, err, y, memory = result
                self.memory = memory
                self.n_steps += 1
                halvings = rejections = 0
                t = t + hs
                grow = 0.9 * max(err, 1e-10) ** (-1.0 / 3.0)
                # keep the step (and the factorised iteration matrix) unless it can grow
                # clearly; never more than 3x at once
                h_try = min(hs * min(3.0, grow) if grow > 1.3 else hs, self.max_step)
                self.memory["h_next"] = np.array(h_try)
        return y

    _last_reason = "no step taken"

    def _step(self, t, y, h):
        """One step; ('newton', reason) / ('error', err) on failure, else ('ok', err, y, memory)."""
        n = self.n_q
        q, v, W = y[:n], y[n:2 * n], y[2 * n:]
        mem = self.memory
        a_n, ab_n, P_n = mem["a"], mem["ab"], mem["powers"]
        b, g = self.beta, self.gamma
        q_pred = q + h * v + h * h * (0.5 - b) * ab_n
        v_pred = v + h * (1 - g) * ab_n
        t1 = t + h
        h_prev = float(mem["h_prev"])
        # predictor: the acceleration extrapolated over the last step
        a_guess = a_n + (h / h_prev) * (a_n - mem["a_prev"]) if h_prev > 0 else a_n
        result = None
        # the contraction of the iteration matrix on an earlier step and that step's local error
        theta_p, err_p = float(mem.get("theta", math.nan)), float(mem.get("err", math.nan))
        if self.jac is not None and self._jacobian_stale(float(v[0])):
            self.jac = None
        if self._speed_moved(float(v[0]), self.FIRST_ITERATE_SPEED_BAND):
            theta_p = math.nan
        for attempt in range(2):
            if self.jac is None or (attempt == 1 and not self._jac_fresh):
                self._jacobian(t, q, v)
                self._factor(h)
                theta_p = math.nan
            elif attempt == 1:
                break                     # a fresh iteration matrix failed too: shorten the step
            elif self._step_changed(h):
                self._factor(h)
                theta_p = math.nan
            result, reason = self._newton(t1, q, q_pred, v_pred, a_n, ab_n, h,
                                          a_guess if attempt == 0 else a_n, theta_p, err_p)
            if result is not None:
                break
            self._last_reason = f"Newton {reason}"
        self._jac_fresh = False
        if result is None:
            return ("newton", self._last_reason)
        a1, ab1, q1, v1, P1, slow, theta_seen = result
        # local error of the displacements, stiff components filtered by the iteration matrix
        import scipy.linalg
        est = self.error_constant * h * h * scipy.linalg.lu_solve(self.lu, ab1 - ab_n, check_finite=False)
        err = float(np.max(np.abs(est) / self.error_scale(q, q1)))
        if not math.isfinite(err):
            return ("newton", "non-finite error estimate")
        if err > 1.0:
            return ("error", err)
        W1 = W + 0.5 * h * (P_n + P1)
        y_new = np.concatenate([q1, v1, W1])
        if not np.all(np.isfinite(y_new)):
            return ("newton", "non-finite state")
        if slow:
            self.jac = None           # slow contraction: a new iteration matrix next step
        memory = dict(a=a1, ab=ab1, powers=P1, a_prev=a_n.copy(), h_prev=np.array(h),
                      h_next=mem["h_next"],
                      theta=np.array(theta_seen if math.isfinite(theta_seen) else theta_p), err=np.array(err))
        return ("ok", err, y_new, memory)

    def _newton(self, t1, q_n, q_pred, v_pred, a_n, ab_n, h, a_guess, theta_p=math.nan, err_p=math.nan):
        """Modified Newton on a_{n+1}; returns ((a, ab, q, v, P, slow, theta) or None, reason), theta the
        contraction of its first iteration, the second correction over the first (nan if Newton stopped
        at its first iterate; the later ratios are smaller, as the iterate nears the solution, and would
        promise the first-iterate rule too much).  theta_p, err_p: the earlier
        contraction of this iteration matrix and the last step's local error (the first-iterate rule)."""
        import scipy.linalg
        am, af, g, b = self.am, self.af, self.gamma, self.beta
        cq = h * h * b * (1 - af) / (1 - am)

        def update(a1):  # algorithmic acceleration, coordinates and rates at a_{n+1} = a1
            ab1 = ((1 - af) * a1 + af * a_n - am * ab_n) / (1 - am)
            return ab1, q_pred + h * h * b * ab1, v_pred + h * g * ab1

        a1 = a_guess.copy()
        previous = None
        theta = 0.5
        theta_first = math.nan
        # the first iterate's predicted distance may be at most this (-1: no rule)
        tp = max(theta_p, self.THETA_FLOOR)
        first_limit = (self.first_share * min(1.0, err_p) * (1.0 - tp) / tp
                       if math.isfinite(theta_p) and math.isfinite(err_p) and tp < 0.5 and self.first_share > 0
                       else -1.0)
        for it in range(self.max_iter):
            ab1, q1, v1 = update(a1)
            f, P1 = self._solve(t1, q1, v1)
            res = a1 - f
            if not np.all(np.isfinite(res)):
                return None, f"non-finite residual at t = {t1:.6g} s"
            da = scipy.linalg.lu_solve(self.lu, res, check_finite=False)
            a1 = a1 - da
            size = float(np.max(np.abs(cq * da) / self.error_scale(q_n, q1)))
            if previous is not None:
                theta = size / previous if previous > 0 else 0.0
                if theta >= 1.0:
                    return None, f"diverging at t = {t1:.6g} s (contraction {theta:.2g})"
                if it == 1:
                    theta_first = theta
            if size == 0.0 or (theta < 1.0 and theta / (1.0 - theta) * size <= self.newton_kappa
                               and (previous is not None or size <= 0.1 * self.newton_kappa)) \
                    or (previous is None and size <= first_limit):
                ab1, q1, v1 = update(a1)
                return (a1, ab1, q1, v1, P1, it >= 4 or theta > 0.5, theta_first), ""
            previous = size
        return None, f"not converged in {self.max_iter} iterations at t = {t1:.6g} s"


def generalized_alpha_coefficients(rho_inf):
    """(alpha_m, alpha_f, gamma, beta) of Chung & Hulbert's generalized-alpha with spectral
    radius ``rho_inf`` at infinite frequency: alpha_m = (2 rho - 1)/(rho + 1), alpha_f =
    rho/(rho + 1), gamma = 1/2 + alpha_f - alpha_m, beta = (gamma + 1/2)^2 / 4."""
    r = float(rho_inf)
    am, af = (2 * r - 1) / (r + 1), r / (r + 1)
    gamma = 0.5 + af - am
    return am, af, gamma, 0.25 * (gamma + 0.5) ** 2


def make_integrator(name, system, rho_inf=0.8, rtol=1e-6, atol=1e-6, max_step=np.inf):
    """Integrator by its parameter name: 'generalized-alpha', 'rk4', 'radau', 'dop853'."""
    common = dict(rtol=rtol, atol=atol, max_step=max_step)
    if name == "generalized-alpha":
        return GeneralizedAlpha(system, rho_inf=rho_inf, **common)
    if name == "rk4":
        return RK4(system, **common)
    if name == "radau":
        return ScipyIVP(system, "Radau", **common)
    if name == "dop853":
        return ScipyIVP(system, "DOP853", **common)
    raise ValueError(f"unknown integrator {name!r}")
