"""``craneval doctor``, ``craneval render`` and ``craneval adequacy``: the renderer's commands."""
from __future__ import annotations

import sys
import time

from scenes.errors import HarnessError


def _progress_bar(total: int, desc: str):
    from harness.progress import Progress
    return Progress(total, f"craneval {desc}", unit="pass")


def cmd_doctor(args) -> int:
    from harness.render import backend
    try:
        info = backend.info() if args.threads is None else (backend.mitsuba(threads=args.threads), backend.info())[1]
    except HarnessError as exc:
        print(f"craneval doctor: nothing can render: {exc}")
        return 2
    import cv2
    import numpy
    print(f"backend        {info.variant}{'' if info.fast else '  (slow: install libllvm19 for llvm_ad_rgb)'}")
    print(f"libLLVM        {info.libllvm_path or '-'}")
    print(f"mitsuba        {info.mitsuba_version}")
    print(f"drjit          {info.drjit_version}")
    print(f"opencv         {cv2.__version__}")
    print(f"numpy          {numpy.__version__}")
    print(f"threads        {info.thread_count}")
    for v, msg in info.probes.items():
        print(f"probe {v:13s} {msg}")
    return 0


def cmd_render(args) -> int:
    from harness.cli.checks import fresh_output_dir
    from harness.experiment.spec import load_experiment
    exp = load_experiment(args.scenario, overrides=args.set)  # validated before anything runs
    scn = exp.scenario
    out = fresh_output_dir(args.out, force=args.force)  # the writer below is atomic: built beside it
    from harness.render.memory import check_renderable
    check_renderable([scn])

    from harness.io.dataset import camera_images, write_dataset
    from harness.render import backend
    from harness.render import hall
    from harness.render.capture import capture_stereo, capture_sway_still
    backend.mitsuba(threads=args.threads)
    t0 = time.perf_counter()
    with _progress_bar(6, f"render {scn.name}") as bar:
        r = hall.HallRenderer(scn)
        bar.update(1)
        stereo = capture_stereo(scn, r, exposure_s=exp.stereo_sensor.exposure_s,
                                progress=lambda n: bar.update(n) if n else None)
        sway = capture_sway_still(scn, r, progress=lambda n: None)
        bar.update(1)
        dn = camera_images(exp, stereo, sway)
        write_dataset(out, scn, stereo, sway, r.object_names, overwrite=args.force, camera_images=dn,
                      integrator=r.integrator_name)
    print(f"craneval render: wrote {out} in {time.perf_counter() - t0:.1f} s "
          f"({backend.info().variant}, {scn.render.spp} spp)")
    return 0


def cmd_adequacy(args) -> int:
    import warnings

    from harness.experiment.spec import load_experiment
    from harness.render import backend
    from harness.render.adequacy import (
        ASSESSMENT_SEEDS,
        MAX_RENDER_TO_SENSOR_NOISE,
        assess_experiment,
    )
    if args.spp is not None and args.spp < 1:
        raise HarnessError(f"--spp must be a positive sample count, got {args.spp}")
    exp = load_experiment(args.scenario, overrides=args.set)
    from harness.render.memory import check_renderable
    check_renderable([exp.scenario])
    backend.mitsuba(threads=args.threads)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = assess_experiment(exp, spp=args.spp)
        if exp.scenario.downlook.enabled:   # the 2-axis rig's view, in its band
            from harness.experiment.sway2d import assess_downlook
            res["downlook"] = assess_downlook(exp.scenario, spp=args.spp or exp.scenario.render.spp)
    print(f"render adequacy of {exp.scenario.name} (max_depth {exp.scenario.render.max_depth}, "
          f"seeds {ASSESSMENT_SEEDS[0]} and {ASSESSMENT_SEEDS[1]}); bound: render noise <= "
          f"{MAX_RENDER_TO_SENSOR_NOISE:.2f} x camera noise")
    print(f"{'camera':8s} {'spp':>6s} {'render DN':>10s} {'camera DN':>10s} {'ratio':>7s}  verdict       spp for bound")
    for which, r in res.items():
        verdict = "adequate" if r.adequate else "TOO NOISY"
        print(f"{which:8s} {r.spp:6d} {r.render_noise_dn:10.3f} {r.sensor_noise_dn:10.3f} {r.ratio:7.3f}  "
              f"{verdict:12s}  {r.recommended_spp}")
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    return 0


def add_parsers(sub) -> None:
    """Register ``doctor``, ``render`` and ``adequacy`` on the ``craneval`` subparsers."""
    from harness.cli.checks import add_output_options
    d = sub.add_parser("doctor", help="show the renderer backend, libLLVM, versions, threads")
    d.add_argument("--threads", type=int, default=None)
    d.set_defaults(func=cmd_doctor)

    r = sub.add_parser("render", help="render one scenario into the dataset layout")
    r.add_argument("scenario", help="scenario TOML file (a preset such as scenes/presets/paper-lab.toml works too)")
    add_output_options(r, set_help="override a scenario key, e.g. -s render.spp=16 (repeatable)")
    r.set_defaults(func=cmd_render)

    a = sub.add_parser("adequacy", help="is the path-tracing noise small against the cameras' own noise?")
    a.add_argument("scenario", help="scenario TOML file")
    a.add_argument("-s", "--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. -s render.max_depth=3 (repeatable)")
    a.add_argument("--spp", type=int, default=None, help="samples per pixel (default: the scenario's)")
    a.add_argument("--threads", type=int, default=None, help="renderer threads (default: all cores)")
    a.set_defaults(func=cmd_adequacy)
