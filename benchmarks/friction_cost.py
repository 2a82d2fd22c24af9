"""What a friction solve costs by how it ended, and where a step that leaves the warm start goes.

    python benchmarks/friction_cost.py [--actions uniform held] [--robots 8] [--seconds 20]

Why held postures cost about twice uniform actions per robot-step (docs/performance.md,
"By action kind"): every physics step of ``--robots`` robots' series of each action kind
(``benchmarks/action_kinds.py``, seed 0, every robot from rest, dynamic model) is
recorded as the friction problem it posed (rows A, speeds b, bounds hi and lo, target z*,
and the active set and multipliers it was warm-started with). Each problem is then solved
again on its own, many times, timed by the stage that ended it
(:data:`earthworm_gym.physics.friction.STATUS_NAMES`), and the problems that left the warm
start for the first polish are timed part by part: the warm start's failed repairs, the
semismooth Newton on the smoothed problem, the polish. Also counted: how many of those
problems revisit an active set during the repairs (a cycle, after which every remaining
try fails too), and how many of their tries a check for that would skip.

The solves run on the heap workspace of
:func:`earthworm_gym.physics.dynamics.make_workspace`, one call per problem, so they cost
more than inside the kernels, where the step is inlined and its scratch on the stack: a
warm solve here costs about twice what it does there (a fixed cost per call, which weighs
most on the cheapest solves), so the ratios to it understate the kernels'. Best of
:data:`ROUNDS` timings each. One thread.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from action_kinds import ACTION_KINDS, MIN_STEPS, action_series
from bench_physics import DT_CONTROL, action_targets
from numba import njit

from earthworm_gym import RobotParams
from earthworm_gym.params import P_A_MAX, P_MAX_ITER, P_SMOOTHING, P_TOL, P_V_MAX
from earthworm_gym.physics import friction as fr
from earthworm_gym.physics.actuator import set_targets
from earthworm_gym.physics.dynamics import dynamic_step, make_workspace
from earthworm_gym.simulate import relaxed_state

#: the recorded problem's arrays, in the order the solvers below take them
FIELDS = ("rows", "speed0", "hi", "lo", "zstar", "code", "lam")
#: the parts of a solve that left the warm start, timed apart
PARTS = ("warm repairs", "smoothed Newton", "polish")
#: timings of each stage and part; the best is kept
ROUNDS = 3
#: the action kinds that need no recorded policy
KINDS = tuple(k for k in ACTION_KINDS if k != "policy")


@njit(cache=True)
def _record(p, body, plan, targets, h, n_sub, rows, speed0, hi, lo, zstar, code, lam,
            status) -> None:
    """One robot's series ``targets`` (T, 2n) through :func:`dynamic_step` with the whole
    solve; problem j (physics step j) into row j of the outputs."""
    ws = make_workspace(plan.shape[0] // 2)
    speed = np.ones(plan.shape[0])
    j = 0
    for t in range(targets.shape[0]):
        set_targets(plan, targets[t], p[P_V_MAX], p[P_A_MAX], speed)
        for _ in range(n_sub):
            code[j] = ws.code  # the warm start the solve gets
            lam[j] = ws.lam
            _, status[j] = dynamic_step(p, body, plan, h, ws, None, None, True)
            rows[j] = ws.rows
            speed0[j] = ws.speed0
            hi[j] = ws.hi
            lo[j] = ws.lo
            zstar[j] = ws.zstar
            j += 1


@njit(cache=True)
def _smoothed(rows, speed0, hi, lo, zstar, p) -> np.ndarray:
    """(P, 3) the smoothed minimiser of every problem, from z* (the solve's stage 2)."""
    K = rows.shape[1]
    sc = make_workspace(K // 2 - 1).solver
    out = np.empty((rows.shape[0], 3))
    for i in range(rows.shape[0]):
        z = zstar[i].copy()
        fr._smoothed_newton(rows[i], speed0[i], hi[i], lo[i], zstar[i], p[P_SMOOTHING],
                            int(p[P_MAX_ITER]), z, sc.hessian, sc.grad, sc.step, sc.trial,
                            sc.row_speed, sc.row_slope)
        out[i] = z
    return out


@njit(cache=True)
def _solve(rows, speed0, hi, lo, zstar, code0, lam0, z_smooth, p, part, reps, rare) -> float:
    """Solve every problem ``reps`` times: ``part`` -1 the whole solve (``rare``: ``None``
    the kernels' fast path, ``True`` with the rare stages), else one of :data:`PARTS` (0,
    1, 2), as :func:`.friction.solve_friction` runs it (the polish from ``z_smooth``,
    :func:`_smoothed`'s). Returns a sum of the results (so that nothing is optimised
    away)."""
    K = rows.shape[1]
    sc = make_workspace(K // 2 - 1).solver
    z = np.empty(3)
    code = np.empty(K)
    lam = np.empty(K)
    eps, max_iter, tol = p[P_SMOOTHING], int(p[P_MAX_ITER]), p[P_TOL]
    acc = 0.0
    for _ in range(reps):
        for i in range(rows.shape[0]):
            A, b, h, lo_i, zs = rows[i], speed0[i], hi[i], lo[i], zstar[i]
            code[:] = code0[i]
            lam[:] = lam0[i]
            if part == -1:
                fr.solve_friction(A, b, h, lo_i, zs, eps, max_iter, tol, z, code, lam, sc, rare)
            elif part == 0:
                if code[0] != fr.CODE_UNKNOWN:
                    for _r in range(fr.WARM_TRIES):
                        if fr._active_set(zs, A, b, h, lo_i, code, lam, tol, z, sc,
                                          fr.ZSCALE_FLOOR):
                            break
                        k = int(sc.fix[0])
                        code[k] = sc.fix[1]
                        lam[k] = sc.fix[2]
            elif part == 1:
                for c in range(3):
                    z[c] = zs[c]
                fr._smoothed_newton(A, b, h, lo_i, zs, eps, max_iter, z, sc.hessian, sc.grad,
                                    sc.step, sc.trial, sc.row_speed, sc.row_slope)
            else:
                fr._polish(z_smooth[i], zs, A, b, h, lo_i, eps, eps, tol, z, code, lam, sc,
                           fr.ZSCALE_FLOOR)
            acc += z[0]
    return acc


@njit(cache=True)
def _cycles(rows, speed0, hi, lo, zstar, code0, lam0, p) -> tuple[int, int, int]:
    """Over the problems with a warm start: (problems whose repairs lead back to an
    (active set, multipliers) state already tried before the last try, tries made, tries
    a check for that would skip)."""
    K = rows.shape[1]
    n_tries = fr.WARM_TRIES
    sc = make_workspace(K // 2 - 1).solver
    z = np.empty(3)
    code = np.empty(K)
    lam = np.empty(K)
    seen_code = np.empty((n_tries, K))
    seen_lam = np.empty((n_tries, K))
    problems = tries = skipped = 0
    for i in range(rows.shape[0]):
        if code0[i, 0] == fr.CODE_UNKNOWN:  # no warm start: no tries
            continue
        code[:] = code0[i]
        lam[:] = lam0[i]
        for t in range(n_tries):
            seen_code[t] = code
            seen_lam[t] = lam
            tries += 1
            if fr._active_set(zstar[i], rows[i], speed0[i], hi[i], lo[i], code, lam, p[P_TOL],
                              z, sc, fr.ZSCALE_FLOOR):
                break
            k = int(sc.fix[0])
            code[k] = sc.fix[1]
            lam[k] = sc.fix[2]
            if t + 1 < n_tries:  # a try follows: does it repeat one already made?
                again = False
                for u in range(t + 1):
                    if (seen_code[u] == code).all() and (seen_lam[u] == lam).all():
                        again = True
                if again:
                    problems += 1
                    skipped += n_tries - (t + 1)
                    break
    return problems, tries, skipped


def record(params: RobotParams, kind: str, robots: int, seconds: float) -> dict[str, np.ndarray]:
    """Every physics step's friction problem of ``robots`` series of ``kind``, and its ending."""
    n = params.n_segments
    K = 2 * (n + 1)
    n_sub = params.substeps(DT_CONTROL)
    steps = round(seconds / DT_CONTROL)
    targets = action_targets(params, action_series(kind, steps, robots, 2 * n, 0))
    total = steps * n_sub * robots
    out = {"rows": np.empty((total, K, 3)), "speed0": np.empty((total, K)),
           "hi": np.empty((total, K)), "lo": np.empty((total, K)), "zstar": np.empty((total, 3)),
           "code": np.empty((total, K)), "lam": np.empty((total, K)),
           "status": np.empty(total, dtype=np.int64)}
    for r in range(robots):
        body, plan = relaxed_state(params)
        part = slice(r * steps * n_sub, (r + 1) * steps * n_sub)
        _record(params.to_array(), body, plan, np.ascontiguousarray(targets[:, r]),
                DT_CONTROL / n_sub, n_sub, *(out[k][part] for k in (*FIELDS, "status")))
    return out


def per_solve_ns(problems: dict[str, np.ndarray], mask: np.ndarray, p: np.ndarray, part: int,
                 rare: bool | None = None, solves: int = 200_000) -> float:
    """Nanoseconds per solve (``part``, ``rare``: see :func:`_solve`) of the problems in
    ``mask``, the best of :data:`ROUNDS`."""
    args = [np.ascontiguousarray(problems[k][mask]) for k in FIELDS]
    args.append(_smoothed(*args[:5], p))
    _solve(*[a[:1] for a in args], p, part, 1, rare)  # compiled and warm
    reps = max(1, solves // int(mask.sum()))
    best = np.inf
    for _ in range(ROUNDS):
        t0 = time.perf_counter()
        _solve(*args, p, part, reps, rare)
        best = min(best, time.perf_counter() - t0)
    return best / (reps * int(mask.sum())) * 1e9


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--actions", nargs="+", default=["uniform", "held"], choices=KINDS)
    ap.add_argument("--robots", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=20.0, help="each series' length (s)")
    args = ap.parse_args()
    if args.robots < 1 or args.seconds < MIN_STEPS * DT_CONTROL:
        ap.error(f"--robots must be >= 1 and --seconds >= {MIN_STEPS * DT_CONTROL:g}")
    params = RobotParams.default()
    p = params.to_array()
    print("| actions | ending | share of steps | ns per solve | / warm |")
    print("|---|---|---|---|---|")
    parts = []
    for kind in args.actions:
        problems = record(params, kind, args.robots, args.seconds)
        status = problems["status"]
        warm_ns = None
        for s in np.unique(status):
            mask = status == s
            # the kernels' fast path, but the whole solve where it ended in a rare stage
            ns = per_solve_ns(problems, mask, p, -1, True if s >= fr.STATUS_DUAL else None)
            warm_ns = ns if s == fr.STATUS_WARM else warm_ns
            ratio = f"{ns / warm_ns:.1f}" if warm_ns else "-"
            print(f"| {kind} | {fr.STATUS_NAMES[s]} | {100 * mask.mean():.2f} % | {ns:.0f} | "
                  f"{ratio} |")
        polish = status == fr.STATUS_POLISH
        if polish.any():
            cyc = _cycles(*[np.ascontiguousarray(problems[k][polish]) for k in FIELDS], p)
            cyc = (*cyc, int(polish.sum()))
            ns = [per_solve_ns(problems, polish, p, j) for j in range(len(PARTS))]
            parts.append((kind, ns, cyc))
    print("\nSolves that ended at the first polish, by part (ns per solve):\n")
    print(f"| actions | {' | '.join(PARTS)} | problems | revisiting a tried active set | "
          "tries a check for that would skip |")
    print("|---|" + "---|" * (len(PARTS) + 3))
    for kind, ns, (revisit, tries, skipped, total) in parts:
        print(f"| {kind} | {' | '.join(f'{x:.0f}' for x in ns)} | {total} | "
              f"{revisit} ({100 * revisit / total:.0f} %) | {skipped} of {tries} "
              f"({100 * skipped / max(tries, 1):.1f} %) |")


if __name__ == "__main__":
    main()
