"""The Newmark kernel family: one compiled step loop per data layout; the tangent map and what
to record are chosen per call.

Both loops integrate ``n_warm + n_rec`` base periods of the scheme of :mod:`.newmark` from
``(x0, v0)`` at ``tau = 0`` and record, over the last ``n_rec`` periods:

* the state at every period start (``x_poi``, ``v_poi``, ``n_rec + 1`` columns);
* the states at the global step indices ``rec_start + k rec_stride`` (``x_rec``, ``v_rec``;
  index 0 is the initial state), as many as ``x_rec`` has columns (none: no such record);
* ``q = qvec . x`` and ``qvec . v`` at every ``q_stride``-th step of each period, from its
  first (``q_smp``, ``dq_smp``; empty: no samples);
* the extremes of every element deflection over every step (``u_ext``);
* with the tangent map, the log growth of the tangent vector over each period
  (``log_growth``; the map and its kinks: :mod:`.tangent`).

:func:`geardyn.integrate.newmark.run_newmark` calls them with ``n_warm = 0`` and no samples,
:func:`geardyn.integrate.tangent.run_tangent` with no state record. Each returns
``(status, steps done)`` and adds the contact-state iterations, fallback steps and unresolved
steps to ``counters``. The records are chosen at run time by the arrays passed: a compare or
two per step, no measurable cost (seed pair, same run: 85.0 against 85.1 M steps/s).

Layouts. ``kernel_2dof`` keeps every quantity of the 2-DOF, 1-element, constant-stiffness
system (the gear pair) in a scalar, so the compiler keeps the state in registers and a step is
a chain of fused multiply-adds; :func:`newmark_any` handles any system with arrays. Merging
the two would cost far more than 10 % (the generic loop on the seed pair, same run: 24-25 M
steps/s against 87-93 M, ``benchmarks/bench_newmark.py``), so both stay.

The tangent map is compiled in or out of each loop (one source each, ``_family_2dof`` and
``_family_any``: :data:`newmark_2dof`, :data:`tangent_2dof`, :data:`newmark_any`,
:data:`tangent_any`; numba prunes the branches on the closure's constant). In the 2-DOF loop a
run-time flag would cost speed: the six tangent variables take registers the step needs and
the step spills (same run: 0.84 against 1.01 of the benchmark's reference). In the generic
loop it costs no speed (0.27-0.30 either way) but compilation: the first ``geardyn simulate``
of a generic system compiled 13.4 s with the tangent code in its loop, 8.6 s without (CPU
seconds, load about 1.5; such figures vary by 30 % with the load on this machine).

Why the common path of a step calls nothing. A call to another compiled function from a step
loop stays a real call unless LLVM inlines it, and whether it does depends on the target CPU's
cost model. The former kernels called ``_excitation2`` (phase rotation and forcing) every
step: for an Intel target LLVM inlined it (85-89 M steps/s on a Xeon), for this AMD EPYC
(``znver3``) it unrolled the helper's loops over the harmonics, which doubled it (416 instead
of 208 LLVM instructions) and put it over the inlining threshold; the call then pushed every
array argument as its 7-word struct (73 words per step) and spilled the live state around it:
17-25 M steps/s, a quarter of the reference. Here the excitation is tabulated once per
:func:`~geardyn.integrate.newmark.prepare` (the same rotation recurrence, reset to phase 0 at
every period end, so the same numbers) and a step reads one row; the contact-state iteration
and the update are written in place. Calls remain only on rare steps (the all-combinations
fallback, a kink of the tangent map); the varying-stiffness solve of the generic loop is
inlined by numba (:func:`._kernel_parts.solve_state`). Checked with ``kernel.inspect_asm``:
no call on the common path of the 2-DOF loop.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from geardyn import jit
from geardyn.integrate._constants import STATUS_BLOWUP, STATUS_OK
from geardyn.integrate._kernel_parts import (
    FMA,
    accel2,
    entries2,
    excitation_table,  # noqa: F401 - called from Python (newmark.py) through this unit
    fallback,
    fallback2,
    initial2,
    initial_state,
    kink_tangent,
    kink_tangent2,
    newmark_coefficients,
    setup2,
    solve_state,
    tangent_accel,
    tangent_start,
)

jit.watch()  # a first run on a machine compiles; the CLI says so on a terminal


def _family_2dof(tangent: bool):
    """The 2-DOF loop with its tangent map compiled in (``tangent``) or out."""

    @njit(cache=True, fastmath=FMA)
    def kernel_2dof(x0, v0, dt, nsp, n_warm, n_rec, M, C, K, Minv, P2, Ainv, load, coord, k0,
                    gap, table, state_tol, max_iter, max_abs, rec_start, rec_stride, x_rec,
                    v_rec, qvec, q_stride, q_smp, dq_smp, x_poi, v_poi, u_ext, log_growth,
                    counters):
        """2 DOF, 1 element, constant stiffness, every quantity a scalar (module docstring).

        The sums of a step are balanced trees compiled with FMA contraction, so results agree
        with the generic loop to rounding.
        """
        a1, a4, a5 = newmark_coefficients(dt)
        m11, m12, m21, m22 = entries2(M)
        p11, p12, p21, p22 = entries2(P2)
        k11, k12, k21, k22 = entries2(K)
        c11, c12, c21, c22 = entries2(C)
        n11, n12, n21, n22 = entries2(Minv)
        l1, l2 = load[0, 0], load[0, 1]
        w1, w2 = coord[0, 0], coord[0, 1]
        qv1, qv2 = qvec[0], qvec[1]
        kc = k0[0]
        b = gap[0]
        tol = state_tol[0]
        i11, i12, i21, i22, g1, g2 = setup2(Ainv, kc, l1, l2)
        last = nsp - 1  # the table row of phase 0 (tau = 0 and every period end)
        E0 = table[last, 2]

        x1, x2 = x0[0], x0[1]
        v1, v2 = v0[0], v0[1]
        u, s, acc1, acc2 = initial2(x1, x2, v1, v2, table[last, 0], table[last, 1], E0, w1, w2, b,
                                    kc, l1, l2, c11, c12, c21, c22, k11, k12, k21, k22,
                                    n11, n12, n21, n22)
        # tangent: the start direction (_kernel_parts.tangent_start) in (x, v), acceleration
        # from the linearised equilibrium
        tx1 = tangent_start(4, 0)
        tx2 = tangent_start(4, 1)
        tv1 = tangent_start(4, 2)
        tv2 = tangent_start(4, 3)
        ta1 = ta2 = 0.0
        if tangent:
            ta1, ta2 = accel2(s, kc, c11, c12, c21, c22, k11, k12, k21, k22, n11, n12, n21, n22,
                              l1, l2, w1, w2, tx1, tx2, tv1, tv2)
        umin = u
        umax = u
        u_prev = u

        n_x = x_rec.shape[1]
        slot = 0
        next_rec = rec_start if n_x > 0 else -1  # -1: nothing (more) to store
        if next_rec == 0:
            x_rec[0, 0], x_rec[1, 0], v_rec[0, 0], v_rec[1, 0] = x1, x2, v1, v2
            slot = 1
            next_rec = rec_stride if slot < n_x else -1
        n_q = q_smp.size
        per_q = nsp // q_stride

        iters = 0
        fallbacks = 0
        unresolved = 0
        step = 0
        status = STATUS_OK
        for p in range(n_warm + n_rec):
            rec = p >= n_warm
            pr = p - n_warm
            if p == n_warm:
                x_poi[0, 0], x_poi[1, 0], v_poi[0, 0], v_poi[1, 0] = x1, x2, v1, v2
                umin = w1 * x1 + w2 * x2 - E0  # deflection at the window start (phase 0)
                umax = umin
            # samples at jstep = 0, q_stride, 2 q_stride, ... (a compare per step: an integer
            # division per step measured several ns, the divider's throughput)
            next_q = 0 if rec and n_q > 0 else -1
            q_slot = pr * per_q
            for jstep in range(nsp):
                if jstep == next_q:
                    q_smp[q_slot] = qv1 * x1 + qv2 * x2
                    dq_smp[q_slot] = qv1 * v1 + qv2 * v2
                    q_slot += 1
                    next_q += q_stride
                step += 1
                F1 = table[jstep, 0]
                F2 = table[jstep, 1]
                E = table[jstep, 2]
                r1 = (F1 + (p11 * v1 + p12 * v2)) + ((m11 * acc1 + m12 * acc2)
                                                    - (k11 * x1 + k12 * x2))
                r2 = (F2 + (p21 * v1 + p22 * v2)) + ((m21 * acc1 + m22 * acc2)
                                                    - (k21 * x1 + k22 * x2))
                un = w1 * x1 + w2 * x2 - E
                # -- contact-state iteration from the previous step's state
                s_prev = s
                ok = False
                d1 = 0.0
                d2 = 0.0
                unew = un
                for _ in range(max_iter):
                    iters += 1
                    k = s + 1
                    d1 = i11[k] * r1 + i12[k] * r2
                    d2 = i21[k] * r1 + i22[k] * r2
                    if s != 0:
                        c = un - s * b
                        d1 -= c * g1[k]
                        d2 -= c * g2[k]
                    unew = un + (w1 * d1 + w2 * d2)
                    if s > 0:
                        ok = unew >= b - tol
                    elif s < 0:
                        ok = unew <= -b + tol
                    else:
                        ok = abs(unew) <= b + tol
                    if ok:
                        break
                    s = 1 if unew > b else (-1 if unew < -b else 0)
                if not ok:
                    fallbacks += 1
                    s, d1, d2, bad = fallback2(un, r1, r2, b, tol, w1, w2, i11, i12, i21, i22,
                                               g1, g2)
                    if bad:
                        unresolved += 1
                    unew = un + (w1 * d1 + w2 * d2)
                # -- tangent
                if tangent:
                    if s != s_prev:
                        # a kink inside the step: linearise piece by piece (.tangent)
                        tx1, tx2, tv1, tv2, ta1, ta2 = kink_tangent2(
                            u_prev, unew, s_prev, s, b, dt, kc, m11, m12, m21, m22,
                            c11, c12, c21, c22, k11, k12, k21, k22, n11, n12, n21, n22,
                            l1, l2, w1, w2, tx1, tx2, tv1, tv2, ta1, ta2)
                    else:
                        # the same step linearised in the state s it ended in (.tangent)
                        k = s + 1
                        y1 = (p11 * tv1 + p12 * tv2) + ((m11 * ta1 + m12 * ta2)
                                                        - (k11 * tx1 + k12 * tx2))
                        y2 = (p21 * tv1 + p22 * tv2) + ((m21 * ta1 + m22 * ta2)
                                                        - (k21 * tx1 + k22 * tx2))
                        e1 = i11[k] * y1 + i12[k] * y2
                        e2 = i21[k] * y1 + i22[k] * y2
                        if s != 0:
                            c = w1 * tx1 + w2 * tx2
                            e1 -= c * g1[k]
                            e2 -= c * g2[k]
                        nt1 = a1 * e1 - tv1
                        nt2 = a1 * e2 - tv2
                        ta1 = a4 * e1 - (a5 * tv1 + ta1)
                        ta2 = a4 * e2 - (a5 * tv2 + ta2)
                        tv1, tv2 = nt1, nt2
                        tx1 += e1
                        tx2 += e2
                # -- Newmark update, blow-up check, records
                nv1 = a1 * d1 - v1
                nv2 = a1 * d2 - v2
                acc1 = a4 * d1 - (a5 * v1 + acc1)
                acc2 = a4 * d2 - (a5 * v2 + acc2)
                v1, v2 = nv1, nv2
                x1 += d1
                x2 += d2
                u_prev = unew
                if rec:
                    umin = min(umin, unew)
                    umax = max(umax, unew)
                if not (abs(x1) <= max_abs and abs(x2) <= max_abs
                        and abs(v1) < np.inf and abs(v2) < np.inf):
                    status = STATUS_BLOWUP
                    break
                if step == next_rec:
                    x_rec[0, slot], x_rec[1, slot], v_rec[0, slot], v_rec[1, slot] = x1, x2, v1, v2
                    slot += 1
                    next_rec = next_rec + rec_stride if slot < n_x else -1
            if status != STATUS_OK:
                break
            if tangent:
                nrm = math.sqrt(tx1 * tx1 + tx2 * tx2 + tv1 * tv1 + tv2 * tv2)
                if rec:
                    log_growth[pr] = math.log(nrm) if nrm > 0.0 else -np.inf
                if nrm > 0.0 and nrm < np.inf:
                    tx1 /= nrm
                    tx2 /= nrm
                    tv1 /= nrm
                    tv2 /= nrm
                    ta1 /= nrm
                    ta2 /= nrm
            if rec:
                x_poi[0, pr + 1], x_poi[1, pr + 1] = x1, x2
                v_poi[0, pr + 1], v_poi[1, pr + 1] = v1, v2
        u_ext[0, 0] = umin
        u_ext[1, 0] = umax
        counters[0] += iters
        counters[1] += fallbacks
        counters[2] += unresolved
        return status, step

    return kernel_2dof


def _family_any(tangent: bool):
    """The loop for any system with its tangent map compiled in (``tangent``) or out."""

    @njit(cache=True, fastmath=FMA)
    def kernel_any(x0, v0, dt, nsp, n_warm, n_rec, M, C, K, Minv, P2, A0, Ainv, varying, load,
                   coord, k0, gap, table, state_tol, max_iter, max_abs, rec_start, rec_stride,
                   x_rec, v_rec, qvec, q_stride, q_smp, dq_smp, x_poi, v_poi, u_ext, log_growth,
                   counters):
        """Any system (module docstring): ``3**n_el`` precomputed inverses ``Ainv``, or with
        ``varying`` element stiffness ``A_s`` assembled from ``A0`` and solved per trial."""
        n = x0.size
        ne = gap.size
        a1, a4, a5 = newmark_coefficients(dt)
        last = nsp - 1  # the table row of phase 0
        # scratch: np.empty only (every other allocator is one more function for numba to compile)
        x = np.empty(n)
        v = np.empty(n)
        a = np.empty(n)
        kk = np.empty(ne)
        r0 = np.empty(n)
        rhs = np.empty(n)
        Aw = np.empty((n, n))
        dx = np.empty(n)
        un = np.empty(ne)
        unew = np.empty(ne)
        s = np.empty(ne, dtype=np.int64)
        s_try = np.empty(ne, dtype=np.int64)
        best_dx = np.empty(n)
        best_s = np.empty(ne, dtype=np.int64)
        tx = np.empty(n)
        tv = np.empty(n)
        ta = np.empty(n)
        ty = np.empty(n)
        te = np.empty(n)
        umin = np.empty(ne)
        umax = np.empty(ne)
        u_prev = np.empty(ne)
        kk_prev = np.empty(ne)
        s_prev = np.empty(ne, dtype=np.int64)
        k_mid = np.empty(ne)
        s_mid = np.empty(ne, dtype=np.int64)
        cuts = np.empty(2 * ne + 2)
        for i in range(n):
            x[i] = x0[i]
            v[i] = v0[i]
            tx[i] = tangent_start(2 * n, i)  # the start direction (_kernel_parts)
            tv[i] = tangent_start(2 * n, n + i)
            ta[i] = 0.0
        for e in range(ne):
            kk[e] = k0[e]
            s[e] = 0
            s_prev[e] = 0

        initial_state(x, v, table, C, K, Minv, coord, gap, load, r0, kk, s, u_prev, a)
        for e in range(ne):
            kk_prev[e] = kk[e]
        if tangent:
            tangent_accel(s, kk, C, K, Minv, load, coord, tx, tv, ta, ty)

        n_x = x_rec.shape[1]
        slot = 0
        next_rec = rec_start if n_x > 0 else -1  # -1: nothing (more) to store
        if next_rec == 0:
            for i in range(n):
                x_rec[i, 0] = x[i]
                v_rec[i, 0] = v[i]
            slot = 1
            next_rec = rec_stride if slot < n_x else -1
        n_q = q_smp.size
        per_q = nsp // q_stride

        iters = 0
        fallbacks = 0
        unresolved = 0
        step = 0
        status = STATUS_OK
        for p in range(n_warm + n_rec):
            rec = p >= n_warm
            pr = p - n_warm
            if p == n_warm:
                for i in range(n):
                    x_poi[i, 0] = x[i]
                    v_poi[i, 0] = v[i]
                for e in range(ne):  # deflections at the window start (phase 0)
                    u = -table[last, n + e]
                    for j in range(n):
                        u += coord[e, j] * x[j]
                    umin[e] = u
                    umax[e] = u
            next_q = 0 if rec and n_q > 0 else -1
            q_slot = pr * per_q
            for jstep in range(nsp):
                if jstep == next_q:
                    qa = 0.0
                    qb = 0.0
                    for i in range(n):
                        qa += qvec[i] * x[i]
                        qb += qvec[i] * v[i]
                    q_smp[q_slot] = qa
                    dq_smp[q_slot] = qb
                    q_slot += 1
                    next_q += q_stride
                step += 1
                # -- right side and deflections at tau_{n+1}
                for i in range(n):
                    acc = table[jstep, i]
                    for j in range(n):
                        acc += P2[i, j] * v[j] + M[i, j] * a[j] - K[i, j] * x[j]
                    r0[i] = acc
                for e in range(ne):
                    u = -table[jstep, n + e]
                    for j in range(n):
                        u += coord[e, j] * x[j]
                    un[e] = u
                    if varying:
                        kk[e] = table[jstep, n + ne + e]
                if tangent:
                    for e in range(ne):
                        s_prev[e] = s[e]
                # -- contact-state iteration from the previous step's states
                ok = False
                for _ in range(max_iter):
                    iters += 1
                    for i in range(n):
                        rhs[i] = r0[i]
                    for e in range(ne):
                        if s[e] != 0:
                            c = kk[e] * (un[e] - s[e] * gap[e])
                            for i in range(n):
                                rhs[i] -= c * load[e, i]
                    if varying:
                        solve_state(s, kk, load, coord, A0, Aw, rhs, dx)
                    else:
                        idx = 0
                        mult = 1
                        for e in range(ne):
                            idx += (s[e] + 1) * mult
                            mult *= 3
                        for i in range(n):
                            acc = 0.0
                            for j in range(n):
                                acc += Ainv[idx, i, j] * rhs[j]
                            dx[i] = acc
                    ok = True
                    for e in range(ne):
                        acc = un[e]
                        for j in range(n):
                            acc += coord[e, j] * dx[j]
                        unew[e] = acc
                        b = gap[e]
                        if s[e] > 0:
                            viol = b - acc
                        elif s[e] < 0:
                            viol = acc + b
                        else:
                            viol = abs(acc) - b
                        if viol > state_tol[e]:
                            ok = False
                    if ok:
                        break
                    for e in range(ne):
                        s[e] = 1 if unew[e] > gap[e] else (-1 if unew[e] < -gap[e] else 0)
                if not ok:
                    fallbacks += 1
                    if fallback(s, varying, Ainv, A0, load, coord, kk, gap, state_tol, r0, un, rhs,
                                Aw, dx, unew, s_try, best_s, best_dx):
                        unresolved += 1
                # -- tangent
                if tangent:
                    kink = False
                    for e in range(ne):
                        if s[e] != s_prev[e]:
                            kink = True
                    if kink:
                        # a kink inside the step: linearise piece by piece (.tangent)
                        kink_tangent(u_prev, unew, s_prev, s, gap, kk_prev, kk, dt, M, C, K, Minv,
                                     load, coord, tx, tv, ta, Aw, ty, te, k_mid, s_mid, cuts)
                    else:
                        for i in range(n):
                            acc = 0.0
                            for j in range(n):
                                acc += P2[i, j] * tv[j] + M[i, j] * ta[j] - K[i, j] * tx[j]
                            ty[i] = acc
                        for e in range(ne):
                            if s[e] != 0:
                                c = 0.0
                                for j in range(n):
                                    c += coord[e, j] * tx[j]
                                c *= kk[e]
                                for i in range(n):
                                    ty[i] -= c * load[e, i]
                        if varying:
                            solve_state(s, kk, load, coord, A0, Aw, ty, te)
                        else:
                            idx = 0
                            mult = 1
                            for e in range(ne):
                                idx += (s[e] + 1) * mult
                                mult *= 3
                            for i in range(n):
                                acc = 0.0
                                for j in range(n):
                                    acc += Ainv[idx, i, j] * ty[j]
                                te[i] = acc
                        for i in range(n):
                            nt = a1 * te[i] - tv[i]
                            ta[i] = a4 * te[i] - a5 * tv[i] - ta[i]
                            tv[i] = nt
                            tx[i] += te[i]
                    for e in range(ne):
                        u_prev[e] = unew[e]
                        kk_prev[e] = kk[e]
                # -- Newmark update, blow-up check, records
                blown = False
                for i in range(n):
                    vi = a1 * dx[i] - v[i]
                    a[i] = a4 * dx[i] - a5 * v[i] - a[i]
                    v[i] = vi
                    x[i] += dx[i]
                    if not (abs(x[i]) <= max_abs and abs(v[i]) < np.inf):
                        blown = True
                if blown:
                    status = STATUS_BLOWUP
                    break
                if rec:
                    for e in range(ne):
                        umin[e] = min(umin[e], unew[e])
                        umax[e] = max(umax[e], unew[e])
                if step == next_rec:
                    for i in range(n):
                        x_rec[i, slot] = x[i]
                        v_rec[i, slot] = v[i]
                    slot += 1
                    next_rec = next_rec + rec_stride if slot < n_x else -1
            if status != STATUS_OK:
                break
            if tangent:
                acc = 0.0
                for i in range(n):
                    acc += tx[i] * tx[i] + tv[i] * tv[i]
                nrm = math.sqrt(acc)
                if rec:
                    log_growth[pr] = math.log(nrm) if nrm > 0.0 else -np.inf
                if nrm > 0.0 and nrm < np.inf:
                    for i in range(n):
                        tx[i] /= nrm
                        tv[i] /= nrm
                        ta[i] /= nrm
            if rec:
                for i in range(n):
                    x_poi[i, pr + 1] = x[i]
                    v_poi[i, pr + 1] = v[i]
        for e in range(ne):
            u_ext[0, e] = umin[e]
            u_ext[1, e] = umax[e]
        counters[0] += iters
        counters[1] += fallbacks
        counters[2] += unresolved
        return status, step

    return kernel_any


#: the kernel family: each loop without and with its tangent map
newmark_2dof = _family_2dof(False)
tangent_2dof = _family_2dof(True)
newmark_any = _family_any(False)
tangent_any = _family_any(True)
