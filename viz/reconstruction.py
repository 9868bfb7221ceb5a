"""Figure of a force reconstruction: true, Qm and reconstructed force against time, and the band errors."""

from __future__ import annotations


def plot_reconstruction(result, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    nc = result.n_contacts
    rows = 2 if result.contacts else 1
    fig, axes = plt.subplots(rows, nc, figsize=(6 * nc, 3.6 * rows), squeeze=False)
    t = result.time
    for c in range(nc):
        ax = axes[0, c]
        if result.true_force is not None:
            ax.plot(t, result.true_force[:, c] / 1e3, "k", lw=0.8, label="true Q")
        if result.qm is not None:
            ax.plot(t, result.qm[:, c] / 1e3, color="tab:orange", lw=0.6, label="Qm (static calibration)")
        ax.plot(t, result.force[:, c] / 1e3, color="tab:blue", lw=0.6, label=f"reconstructed ({result.method})")
        ax.fill_between(t, result.lower[:, c] / 1e3, result.upper[:, c] / 1e3, color="tab:blue", alpha=0.2, lw=0)
        v = result.valid
        if v.any() and not v.all():
            ax.axvspan(t[0], t[v][0], color="0.85", lw=0)
            ax.axvspan(t[v][-1], t[-1], color="0.85", lw=0)
        ax.set_xlabel("time, s")
        ax.set_ylabel("vertical contact force, kN")
        ax.set_title(f"contact {c}, {result.speed_label}")
        ax.legend(fontsize=7)
        if result.contacts:
            b = result.contacts[c]
            ax = axes[1, c]
            f = b["bands_hz"]
            ax.semilogx(f, [float("nan") if e is None else e for e in b["error_db"]], "o-", label="reconstructed")
            if "qm_error_db" in b:
                ax.semilogx(f, [float("nan") if e is None else e for e in b["qm_error_db"]], "s-", label="Qm")
            for y in (-1, 1):
                ax.axhline(y, color="0.5", lw=0.6, ls="--")
            ax.set_xlabel("one-third-octave band, Hz")
            ax.set_ylabel("level error against true Q, dB")
            ax.legend(fontsize=7)
            ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
