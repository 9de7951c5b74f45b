"""vt-mcap: inspect vt_drake MCAP logs without any other tool.

vt-mcap info LOG                         duration, size, topics (schema, count, rate), episodes, metadata
vt-mcap cat LOG TOPIC [--start S --end S --limit N]   messages as JSON lines (images summarised)
vt-mcap frames LOG --out DIR [--topic /camera/rgb --start S --end S --mp4]   PNG frames (+ MP4)
vt-mcap plot LOG --out plot.png [--episode 0]   F/T and end-effector trajectories, stage changes marked,
                                                perturbations (occlusion, pushes) shaded
vt-mcap html LOG --out ep.html [--episode 0] [--frames DIR]   the episode as an offline Meshcat page:
                                                the scene animated from the logged poses (no re-simulation)
"""

import json
import sys
from pathlib import Path

import cv2
import numpy as np

from sims.cli import Parser, command, count_arg, natural_arg, non_negative_arg, output_path
from vt_drake.recording.reader import NS, LogError, open_log
from vt_drake.recording.topics import STAGE_NAMES, TOPIC_BY_NAME
from vt_drake.reporting import pyplot


def _seconds_to_ns(value):
    return None if value is None else round(value * NS)


def info(log, args):
    start, end = log.time_range()
    size = log.path.stat().st_size
    print(f"file:      {log.path}  ({size / 1e6:.2f} MB)")
    if log.recovered:
        print(f"recovered: {log.recovered[0]} messages from the first {log.recovered[1]} of {log.recovered[2]} bytes")
    duration = (end - start) / NS
    print(f"duration:  {duration:.3f} s  ({start / NS:.3f} .. {end / NS:.3f} s)")
    print("topics:")
    for topic, (schema, count) in sorted(log.topics().items()):
        rate = (count - 1) / duration if duration > 0 and count > 1 else 0.0
        print(f"  {topic:22s} {schema:26s} {count:8d} msgs  {rate:8.1f} Hz")
    print("episodes:")
    for e in log.episodes():
        extra = "  ".join(f"{k}={v}" for k, v in e.info.items() if k not in {"index", "seed", "start_ns", "end_ns"})
        print(f"  {e.index}: seed {e.seed}  {e.start_ns / NS:.3f} .. {e.end_ns / NS:.3f} s  {extra}")
    print("metadata:")
    for key, value in sorted(log.metadata.get("vt_drake", {}).items()):
        if key != "scenario":
            print(f"  {key}: {value}")
    if args.scenario:
        print(log.metadata["vt_drake"]["scenario"])


def _summarise(value):
    if isinstance(value, np.ndarray):
        finite = value[np.isfinite(value)] if value.dtype.kind == "f" else value
        stats = (
            {"min": float(finite.min()), "max": float(finite.max()), "mean": float(finite.mean())}
            if finite.size
            else {}
        )
        return {"image": list(value.shape), "dtype": str(value.dtype), **stats}
    return value


def cat(log, args):
    topics = log.topics()
    if args.topic not in topics:
        raise LogError(f"{log.path}: no topic {args.topic!r}; topics are {sorted(topics)}")
    for n, (topic, time_ns, value) in enumerate(
        log.messages(args.topic, _seconds_to_ns(args.start), _seconds_to_ns(args.end))
    ):
        if args.limit is not None and n >= args.limit:
            break
        print(json.dumps({"topic": topic, "t": time_ns / NS, "data": _summarise(value)}))


def to_bgr(topic: str, image: np.ndarray) -> np.ndarray:
    """An 8-bit colour picture of any camera topic (depth and label false-coloured)."""
    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    if image.dtype.kind == "f":  # depth, m
        finite = np.isfinite(image)
        near, far = (image[finite].min(), image[finite].max()) if finite.any() else (0.0, 1.0)
        scaled = np.where(finite, (image - near) / max(far - near, 1e-9), 1.0)
        return cv2.applyColorMap((255 * (1 - scaled)).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
    ids = image.astype(np.int64)  # label: one colour per body id
    palette = np.random.default_rng(0).integers(0, 255, size=(int(ids.max()) + 1, 3), dtype=np.uint8)
    return palette[np.clip(ids, 0, None)]


def frames(log, args):
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written, video = [], None
    for _, time_ns, image in log.messages(args.topic, _seconds_to_ns(args.start), _seconds_to_ns(args.end)):
        picture = to_bgr(args.topic, image)
        path = out / f"{args.topic.strip('/').replace('/', '_')}_{time_ns // 1_000_000:08d}ms.png"
        cv2.imwrite(str(path), picture)
        written.append(path)
        if args.mp4:
            if video is None:
                fps = log.scenario.camera.fps
                video = cv2.VideoWriter(
                    str(out / "frames.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), fps, picture.shape[1::-1]
                )
            video.write(picture)
    if video is not None:
        video.release()
    if not written:
        raise LogError(f"{log.path}: no {args.topic} frames in the requested range")
    print(f"{len(written)} frames -> {out}" + (f" (and {out / 'frames.mp4'})" if args.mp4 else ""))


PERTURBATION_SHADES = {"/perturbation/occlusion": ("occluded", "0.6"), "/perturbation/push": ("pushed", "tab:orange")}


def intervals(times, active, period: float) -> list[tuple[float, float]]:
    """[start, end) spans where ``active`` holds, from samples every ``period`` s at ``times``."""
    spans = []
    for t, on in zip(times, active, strict=True):
        if on and spans and abs(spans[-1][1] - t) < period / 2:
            spans[-1] = (spans[-1][0], t + period)
        elif on:
            spans.append((t, t + period))
    return spans


def perturbation_intervals(log, episode) -> dict[str, list[tuple[float, float]]]:
    """Per recorded perturbation topic, the spans (s in the episode) while it acted."""
    out = {}
    for topic in PERTURBATION_SHADES:
        if topic not in log.topics():
            continue
        times, active = [], []
        for _, time_ns, value in log.messages(topic, episode.start_ns, episode.end_ns):
            times.append((time_ns - episode.start_ns) / NS)
            active.append(value["occluded"] if "occluded" in value else any(value["force"]))
        period = 1 / TOPIC_BY_NAME[topic].rate
        out[topic] = intervals(times, active, period)
    return out


def plot(log, args):
    plt = pyplot()

    episodes = {e.index: e for e in log.episodes()}
    if args.episode not in episodes:
        raise LogError(f"{log.path}: no episode {args.episode}; episodes are {sorted(episodes)}")
    e = episodes[args.episode]
    series = {"/ft/wrench": ([], []), "/robot/ee": ([], []), "/task/stage": ([], [])}
    for topic, time_ns, value in log.messages(list(series), e.start_ns, e.end_ns):
        t = (time_ns - e.start_ns) / NS
        if topic == "/ft/wrench":
            row = value["force"] + value["torque"]
        elif topic == "/robot/ee":
            row = value["position"]
        else:
            row = [value["stage"]]
        series[topic][0].append(t)
        series[topic][1].append(row)
    figure, (ax_f, ax_t, ax_x) = plt.subplots(3, 1, sharex=True, figsize=(9, 8))
    t_ft, ft = np.array(series["/ft/wrench"][0]), np.array(series["/ft/wrench"][1]).reshape(-1, 6)
    for i, axis in enumerate("xyz"):
        ax_f.plot(t_ft, ft[:, i], label=f"f_{axis}")
        ax_t.plot(t_ft, ft[:, 3 + i], label=f"τ_{axis}")
    t_x, x = np.array(series["/robot/ee"][0]), np.array(series["/robot/ee"][1]).reshape(-1, 3)
    for i, axis in enumerate("xyz"):
        ax_x.plot(t_x, x[:, i], label=f"p_WE,{axis}")
    ax_f.set_ylabel("force in S (N)")
    ax_t.set_ylabel("torque in S (N·m)")
    ax_x.set_ylabel("peg tip in W (m)")
    ax_x.set_xlabel("time in episode (s)")
    stages = series["/task/stage"]
    previous = 0
    for t, (stage,) in zip(*stages, strict=True):
        if stage != previous:
            for axis in (ax_f, ax_t, ax_x):
                axis.axvline(t, color="k", linestyle="--", linewidth=0.8)
            ax_f.annotate(STAGE_NAMES[stage], (t, 1.0), xycoords=("data", "axes fraction"), rotation=90, va="top")
            previous = stage
    if "stop_time" in e.info:  # the protective stop that ended the episode
        t_stop = float(e.info["stop_time"])
        for axis in (ax_f, ax_t, ax_x):
            axis.axvline(t_stop, color="red", linewidth=1.5, label="protective stop" if axis is ax_x else None)
        ax_t.annotate(
            f"stop: {e.info['stop']}",
            (t_stop, 1.0),
            xycoords=("data", "axes fraction"),
            color="red",
            rotation=90,
            va="top",
            ha="right",
        )
    for topic, spans in perturbation_intervals(log, e).items():
        label, colour = PERTURBATION_SHADES[topic]
        for k, (start, end) in enumerate(spans):
            for axis in (ax_f, ax_t, ax_x):
                axis.axvspan(start, end, color=colour, alpha=0.25, label=label if k == 0 and axis is ax_x else None)
    for axis in (ax_f, ax_t, ax_x):
        axis.legend(loc="upper right", fontsize=8)
        axis.grid(alpha=0.3)
    figure.suptitle(f"{log.path.name}: episode {e.index} (seed {e.seed}, {e.info.get('outcome', '?')})")
    figure.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.out, dpi=100)
    print(f"plot -> {args.out}")


def replay(log, args):
    from vt_drake.replay import replay_html

    page = replay_html(log, args.episode)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(page)
    print(f"replay -> {args.out} ({len(page) / 1e6:.1f} MB; open it in a browser)")
    if args.frames:
        from vt_drake.replay import screenshot_frames

        shots, errors, _ = screenshot_frames(args.out, args.frames)
        print(f"frames -> {', '.join(str(p) for p in shots.values())}" + (f"; page errors: {errors}" if errors else ""))


def main(argv=None):
    parser = Parser(prog="vt-mcap", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    p = commands.add_parser("info")
    p.add_argument("log")
    p.add_argument("--scenario", action="store_true", help="also print the resolved scenario")
    p = commands.add_parser("cat")
    p.add_argument("log")
    p.add_argument("topic")
    p.add_argument("--start", type=non_negative_arg, help="s")
    p.add_argument("--end", type=non_negative_arg, help="s")
    p.add_argument("--limit", type=count_arg)
    p = commands.add_parser("frames")
    p.add_argument("log")
    p.add_argument("--out", required=True)
    p.add_argument("--topic", default="/camera/rgb", choices=["/camera/rgb", "/camera/depth", "/camera/label"])
    p.add_argument("--start", type=non_negative_arg, help="s")
    p.add_argument("--end", type=non_negative_arg, help="s")
    p.add_argument("--mp4", action="store_true")
    p = commands.add_parser("plot")
    p.add_argument("log")
    p.add_argument("--out", required=True)
    p.add_argument("--episode", type=natural_arg, default=0)
    p = commands.add_parser("html")
    p.add_argument("log")
    p.add_argument("--out", required=True)
    p.add_argument(
        "--frames", metavar="DIR", help="also its first and last frame as PNG (headless Chromium, playwright)"
    )
    p.add_argument("--episode", type=natural_arg, default=0)
    args = parser.parse_args(argv)
    outputs = []  # checked before the log is read; a folder's as a file in it
    if args.command in ("plot", "html"):
        outputs.append(("--out", args.out))
    if args.command == "frames":
        outputs.append(("--out", Path(args.out) / "frame.png"))
    if args.command == "html" and args.frames:
        outputs.append(("--frames", Path(args.frames) / "end.png"))
    for flag, path in outputs:
        output_path(path, flag)
    try:
        log = open_log(args.log)
        {"info": info, "cat": cat, "frames": frames, "plot": plot, "html": replay}[args.command](log, args)
    except LogError as e:
        print(f"vt-mcap: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `vt-mcap cat ... | head`
        return 0
    return 0


cli = command(main, "vt-mcap")

if __name__ == "__main__":
    sys.exit(cli())
