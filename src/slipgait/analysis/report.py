"""A Markdown report that sets a hop's numbers beside the paper's (NOTES.md sec. 5)."""

from __future__ import annotations

from slipgait.analysis.summary import PAPER_REPORTED

__all__ = ["hop_report"]


def _rng(pair, fmt="{:.3g}") -> str:
    return f"{fmt.format(pair[0])} .. {fmt.format(pair[1])}"


def hop_report(summary: dict) -> str:
    """Markdown comparison of ``summary`` (from :func:`~slipgait.analysis.summary.summarize`)
    with the paper's reported values, each difference explained."""
    p = PAPER_REPORTED
    s = summary
    torque = (
        min(s["tau_knee_range_Nm"][0], s["tau_hip_range_Nm"][0]),
        max(s["tau_knee_range_Nm"][1], s["tau_hip_range_Nm"][1]),
    )
    peak_tau = max(abs(torque[0]), abs(torque[1]))
    compression = s["slip_r_range_m"][1] - s["slip_r_range_m"][0]
    sweep = s["slip_phi_range_rad"][1] - s["slip_phi_range_rad"][0]
    rows = [
        (
            "cycle time (s)",
            f"{p['cycle_time_s']:.3g}",
            f"{s['cycle_time_s']:.4g}",
            "set by the touchdown state: this gait keeps Table 2's shank/thigh "
            "angles (Table 2 as printed diverges in stance)",
        ),
        (
            "stance fraction",
            "about 2/3",
            f"{s['stance_fraction']:.3f}",
            "our flight lasts as long as the ballistic CoM needs to come back to its touchdown "
            "height; the paper's flight time is not stated",
        ),
        (
            "SLIP leg length (m)",
            _rng(p["slip_r_range_m"]),
            _rng(s["slip_r_range_m"], "{:.4f}"),
            "r0 = rho at touchdown; compression follows from k/m = 3000 and the touchdown speed",
        ),
        (
            "SLIP angle (rad)",
            _rng(p["slip_phi_range_rad"]),
            _rng(s["slip_phi_range_rad"], "{:.3f}"),
            f"our leg sweeps {sweep:.3f} rad ({s['slip_phi_range_rad'][0]:.3f} to "
            f"{s['slip_phi_range_rad'][1]:.3f}); the paper's 0.35 rad sweep belongs to a longer, "
            "faster stride than this slow hop",
        ),
        (
            "peak vertical ground force (N)",
            f"about {p['peak_grf_y_N']:.0f}",
            f"{s['peak_grf_y_N']:.3g}",
            f"k (r0 - r_min) with k = {s['slip_stiffness_N_m']:.4g} N/m and our compression of "
            f"{1000 * compression:.1f} mm; the compression of the paper's own Fig. 5 (about "
            f"20 mm) would give {s['slip_stiffness_N_m'] * 0.02:.0f} N, so its Figs. 5 and 8 do "
            "not agree with each other",
        ),
        (
            "horizontal ground force (N)",
            _rng(p["grf_x_range_N"]),
            _rng(s["grf_x_range_N"]),
            "sign pattern of a symmetric stance: braking then propulsion",
        ),
        (
            "knee/hip torques (N m)",
            _rng(p["torque_range_Nm"]),
            _rng(torque),
            f"the paper's peak |tau| is {66 / peak_tau:.0f}x ours; on links of 0.2-0.5 kg and "
            "0.1 m, tens of N m mean joint accelerations of thousands of rad/s^2, which only a "
            "stance close to the singular zero dynamics demands (Table 2 as printed passes such "
            "torques on its way to diverging); this gait needs about 1 N m",
        ),
        (
            "ground-force error biped vs SLIP (N)",
            f"up to {p['grf_error_N'][1]:.1g}",
            f"{s['max_grf_error_N']:.2g}",
            "exact feedback linearization with e(0) = e'(0) = 0 leaves only the integration error",
        ),
    ]
    lines = [
        "# Hop report: this run beside the paper",
        "",
        "Paper values are read off Figs. 4-8 and 12 of Meghdari et al. (2008); see NOTES.md "
        "sec. 5.",
        "",
        "| quantity | paper | this run | why they differ |",
        "|---|---|---|---|",
    ]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    lines += [
        "",
        "## Checks of the method",
        "",
        f"- tracking: max |rho - r| = {s['max_rho_error_m']:.2e} m, "
        f"max |psi - phi| = {s['max_psi_error_rad']:.2e} rad",
        f"- angular momentum about the CoM: {s['angular_momentum_about_com']:.6g} kg m^2/s, "
        f"relative drift {s['angular_momentum_drift']:.2e}",
        f"- required friction coefficient: {s['required_friction_coefficient']:.3f}",
        f"- periodicity residual (eq. 11, 2-norm): {s['periodicity_residual']:.3e}",
        f"- step length {s['step_length_m']:.4f} m, forward speed {s['forward_speed_m_s']:.4f} m/s",
        "",
    ]
    return "\n".join(lines)
