"""flexwheel reconstruct: the vertical contact forces from an instrumented wheelset's bridge signals."""

from __future__ import annotations

from flexwheel.cli.common import add_geometry_argument, check_speed, finite_float
from flexwheel.model.errors import AnalysisError

HELP = "reconstruct the vertical contact force of each wheel from the bridge signals (inverting the model)"


def add_arguments(p) -> None:
    p.add_argument(
        "signals", metavar="SIGNALS", help="a flexwheel simulate results.h5, or measured channels (.csv/.h5)"
    )
    p.add_argument(
        "--speed-kmh",
        type=finite_float("speed-kmh"),
        help="running speed, km/h (default: the signals' speed_kmh channel, which may change over the record)",
    )
    add_geometry_argument(p)
    p.add_argument("--mesh-size", type=finite_float("mesh-size"), help="element size, m (default: the run's)")
    p.add_argument("--layout", type=int, default=16, help="gauges a bridge (default 16; must match the run's)")
    p.add_argument(
        "--method",
        default="deconvolution",
        help="deconvolution (default; one speed) or kalman (follows a changing speed)",
    )
    p.add_argument("--out", metavar="DIR", default="runs/reconstruction", help="output folder")
    p.add_argument("--fmax-hz", type=finite_float("fmax-hz"), default=2000.0, help="highest frequency, Hz (2000)")
    p.add_argument("--fmin-hz", type=finite_float("fmin-hz"), default=20.0, help="lowest error band, Hz (20)")
    p.add_argument(
        "--noise-rms", type=finite_float("noise-rms"), default=0.0, help="add white noise, times each channel's rms"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the added noise (default 0)")
    p.add_argument("--sample-rate-hz", type=finite_float("sample-rate-hz"), help="of measured channels without time")
    p.add_argument("--support", choices=("suspended", "clamped"), help="default: the run's (suspended if measured)")
    p.add_argument(
        "--mass",
        choices=("consistent", "lumped"),
        help="model mass (default: the run's, lumped; consistent if measured)",
    )
    p.add_argument("--loss-factor", type=finite_float("loss-factor"), help="wheelset loss factor (run: 0, else 1e-3)")
    p.add_argument("--rayleigh", metavar="ALPHA,BETA", help="Rayleigh damping, 1/s and s (default: the run's)")
    p.add_argument(
        "--damping-scale", type=finite_float("damping-scale"), default=1.0, help="the run's Rayleigh damping times this"
    )
    p.add_argument(
        "--damper-scale",
        type=finite_float("damper-scale"),
        default=1.0,
        help="the primary suspension's dampers times this (suspended models)",
    )
    p.add_argument("--lambda", dest="lam", type=finite_float("lambda"), help="Tikhonov lambda (default: GCV)")
    p.add_argument("--png", metavar="OUT", help="draw true, Qm and reconstructed force and the band errors")


def run(args) -> int:
    if args.speed_kmh is not None:
        check_speed(args.speed_kmh)
    if args.noise_rms < 0:
        raise AnalysisError(f"noise-rms: must be >= 0, got {args.noise_rms:g}")
    if args.damping_scale < 0:
        raise AnalysisError(f"damping-scale: must be >= 0, got {args.damping_scale:g}")
    if args.damper_scale < 0:
        raise AnalysisError(f"damper-scale: must be >= 0, got {args.damper_scale:g}")
    rayleigh = None
    if args.rayleigh is not None:
        try:
            rayleigh = tuple(float(v) for v in args.rayleigh.split(","))
        except ValueError:
            rayleigh = ()
        if len(rayleigh) != 2:
            raise AnalysisError(f"rayleigh: expected ALPHA,BETA (1/s, s), got {args.rayleigh!r}")
    from flexwheel.scenarios.reconstruct import ReconstructRequest, read_signals, reconstruct, write_outputs

    sig = read_signals(args.signals, args.sample_rate_hz)
    req = ReconstructRequest(
        speed_kmh=args.speed_kmh,
        geometry=args.geometry,
        mesh_size=args.mesh_size,
        layout=args.layout,
        fmax_hz=args.fmax_hz,
        fmin_hz=args.fmin_hz,
        method=args.method,
        noise_rms=args.noise_rms,
        seed=args.seed,
        sample_rate_hz=args.sample_rate_hz,
        support=args.support,
        mass=args.mass,
        loss_factor=args.loss_factor,
        rayleigh=rayleigh,
        damping_scale=args.damping_scale,
        damper_scale=args.damper_scale,
        lam=args.lam,
    )
    res = reconstruct(sig, req)
    out = write_outputs(res, args.out)
    print(res.table())
    print(f"  results: {out / 'reconstruction.h5'}, {out / 'summary.json'}")
    if args.png:
        res.plot(args.png)
    return 0
