"""The last step of the calibration: one Levenberg-Marquardt on poses, segment scales and marker offsets.

The alternation of :mod:`synergy_addon.mocap.calibration` (IK of the calibration
frames, then a linear fit of scales and offsets with the rotations held)
approaches the optimum slowly, since the poses absorb length errors;
:func:`joint_refine` finishes it with all unknowns at once.

Units: metres and radians; residuals in mm.
"""

from __future__ import annotations

import numpy as np


def joint_refine(model, problem, qs, pos, present, template, offsets, stiffness, moving, n_iter):
    """Levenberg-Marquardt on the calibration poses, segment scales and marker offsets at once.

    Unknowns: the ``moving`` DoF of every calibration frame, one scale per segment and
    a correction ``delta`` per marker (offset = scale * template + delta). The
    Jacobian of a marker with respect to the poses is the IK one; with respect to
    the scales and corrections it is the linear map of the calibration's linear step.
    ``stiffness``: (offset pull per marker ``(n_markers,)``, scale pull, scale bounds
    ``(lower, upper)``, each a number or one per segment).
    Modifies ``model.scales``, ``qs`` and ``problem.offsets``; returns the offsets and the RMS (mm).
    """
    k_off, k_scale, bounds = stiffness
    n_f, n_m, n_b, n_q = qs.shape[0], len(problem.body), len(model.bodies), moving.size
    w = np.sqrt(np.where(present, problem.weights[None, :], 0.0))  # (n_f, n_m)
    seg = problem.body
    scales = model.scales.copy()
    delta = offsets - scales[seg][:, None] * template
    target = np.where(present[..., None], pos, 0.0)

    def evaluate(qs_, scales_, delta_):
        model.scales = scales_
        model.prepare()
        problem.offsets = scales_[seg][:, None] * template + delta_
        x, rot, _, axis_w, origin_w = problem.markers(qs_)
        r = (target - x) * w[..., None]
        cost = float(np.sum(r**2) + np.sum(k_off[:, None] * delta_**2) + k_scale * np.sum((scales_ - 1) ** 2))
        return x, rot, axis_w, origin_w, r, cost

    x, rot, axis_w, origin_w, r, cost = evaluate(qs, scales, delta)
    lam = 1e-3
    for _ in range(n_iter):
        jac = refine_jacobian(model, problem, x, rot, axis_w, origin_w, w, template, moving, k_off, k_scale)
        res = np.concatenate(
            [r.reshape(-1), -np.sqrt(k_scale) * (scales - 1), -(np.sqrt(k_off)[:, None] * delta).reshape(-1)]
        )
        h, g = jac.T @ jac, jac.T @ res
        gain = 0.0
        while lam <= 1e8:
            hd = h + lam * np.diag(np.diag(h) + 1e-9)
            try:
                step = np.linalg.solve(hd, g)
            except np.linalg.LinAlgError:
                step = np.linalg.lstsq(hd, g, rcond=None)[0]
            qs_new = qs.copy()
            # poses are not clipped to the joint limits here: projected steps stall the joint fit,
            # and the calibration poses only serve to place joint centres and markers
            qs_new[:, moving] = qs[:, moving] + step[: n_f * n_q].reshape(n_f, n_q)
            scales_new = np.clip(scales + step[n_f * n_q : n_f * n_q + n_b], *bounds)
            delta_new = delta + step[n_f * n_q + n_b :].reshape(n_m, 3)
            out = evaluate(qs_new, scales_new, delta_new)
            if out[-1] <= cost:
                qs[:], scales, delta = qs_new, scales_new, delta_new
                x, rot, axis_w, origin_w, r, cost_new = out
                gain, cost = cost - cost_new, cost_new
                lam = max(lam * 0.3, 1e-9)
                break
            lam *= 10.0
        if gain <= 1e-9 * cost + 1e-16:
            break
    evaluate(qs, scales, delta)
    d2 = np.sum((target - x) ** 2, axis=2)[w > 0]
    return problem.offsets.copy(), float(np.sqrt(d2.mean()) * 1000) if d2.size else float("nan")


def refine_jacobian(model, problem, x, rot, axis_w, origin_w, w, template, moving, k_off, k_scale):
    """The weighted Jacobian of :func:`_joint_refine`: poses, scales, offset corrections, then priors."""
    n_f, n_m, n_b, n_q = x.shape[0], len(problem.body), len(model.bodies), moving.size
    seg = problem.body
    jq = problem.jacobian(x, axis_w, origin_w)[..., moving] * w[..., None, None]  # (n_f, n_m, 3, n_q)
    # d x_m / d s_p: the rotated unscaled offset of p's child on m's chain, and the template offset
    js = np.zeros((n_f, n_m, n_b, 3))
    for m in range(n_m):
        for k in model.ancestors(int(seg[m]))[:-1]:
            p = int(model.parents[k])
            js[:, m, p] += rot[:, p] @ model.offsets[k]
    js[:, np.arange(n_m), seg] += np.einsum("fmij,mj->fmi", rot[:, seg], template)
    js = np.swapaxes(js, 2, 3) * w[..., None, None]  # (n_f, n_m, 3, n_b)
    jd = rot[:, seg] * w[..., None, None]  # (n_f, n_m, 3, 3)
    jac = np.zeros((n_f * n_m * 3 + n_b + 3 * n_m, n_f * n_q + n_b + 3 * n_m))
    for f in range(n_f):
        rows = slice(f * n_m * 3, (f + 1) * n_m * 3)
        jac[rows, f * n_q : (f + 1) * n_q] = jq[f].reshape(-1, n_q)
        jac[rows, n_f * n_q : n_f * n_q + n_b] = js[f].reshape(-1, n_b)
        block = np.zeros((n_m, 3, n_m, 3))
        block[np.arange(n_m), :, np.arange(n_m), :] = jd[f]
        jac[rows, n_f * n_q + n_b :] = block.reshape(n_m * 3, n_m * 3)
    base = n_f * n_m * 3
    jac[base : base + n_b, n_f * n_q : n_f * n_q + n_b] = np.sqrt(k_scale) * np.eye(n_b)
    jac[base + n_b :, n_f * n_q + n_b :] = np.diag(np.repeat(np.sqrt(k_off), 3))
    return jac
