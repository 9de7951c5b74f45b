"""Replay pages: an episode of an MCAP log as a self-contained Meshcat HTML animation, without re-simulating.

``replay_html(log, episode)`` rebuilds the scene from the log's recorded scenario (the station's geometry,
illustration role), then poses it at every ``/robot/joint_states`` sample of the episode (the arm's joint
angles; the box's pose from ``/tf``, constant within an episode) into Meshcat's animation recording, with
the camera placed over the box to see the peg and the hole. The page (Meshcat's ``StaticHtml``) works
offline from a file: a time slider and play/pause in its "Animations" folder. The peg's stage and the F/T
reading go into the page's title and a small overlay, per 20 Hz step, as text.
"""

import html
import json
from pathlib import Path

import numpy as np

from vt_drake.recording.reader import NS, LogError, McapLog


def _episode(log: McapLog, index: int):
    episodes = {e.index: e for e in log.episodes()}
    if index not in episodes:
        raise LogError(f"{log.path}: no episode {index}; episodes are {sorted(episodes)}")
    return episodes[index]


def replay_html(log: McapLog, index: int = 0) -> str:
    """The HTML page of episode ``index`` of ``log`` (an ``open_log`` result)."""
    from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizer, MeshcatVisualizerParams

    from vt_drake.station import build_station

    episode = _episode(log, index)
    scenario = log.scenario  # the resolved scenario the episode ran (open_log refuses a foreign file)
    joints, times, box, overlay = [], [], None, []
    for topic, time_ns, value in log.messages(
        ["/robot/joint_states", "/tf", "/task/stage", "/ft/wrench"], episode.start_ns, episode.end_ns
    ):
        t = (time_ns - episode.start_ns) / NS
        if topic == "/robot/joint_states":
            joints.append(value["position"])
            times.append(t)
        elif topic == "/tf" and box is None:
            box = value["box"]
        elif topic == "/task/stage":
            overlay.append([round(t, 3), value["name"], None])
        elif topic == "/ft/wrench" and overlay and overlay[-1][2] is None:
            overlay[-1][2] = [round(f, 2) for f in value["force"]]
    if not joints or box is None:
        raise LogError(f"{log.path}: episode {index} has no /robot/joint_states or /tf to replay")
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    station = build_station(scenario, meshcat=meshcat)  # its MeshcatVisualizer draws the illustration geometry
    (visualizer,) = [s for s in station.diagram.GetSystems() if isinstance(s, MeshcatVisualizer)]
    plant, context = station.plant, station.diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    visualizer_context = visualizer.GetMyMutableContextFromRoot(context)
    w, qx, qy, qz = box[3:]
    yaw = float(np.arctan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz)))
    table_top = plant.GetFrameByName("table_top").CalcPoseInWorld(plant_context).translation()
    station.box.joint.set_pose(plant_context, [box[0] - table_top[0], box[1] - table_top[1]], yaw)
    visualizer.StartRecording(set_transforms_while_recording=False)
    fps = 1.0 / MeshcatVisualizerParams().publish_period  # the station's visualizer keeps the default
    last_frame = -1
    for t, q in zip(times, joints, strict=True):
        frame = round(t * fps)
        if frame == last_frame:
            continue  # one pose a frame of the recording
        last_frame = frame
        context.SetTime(t)
        plant.SetPositions(plant_context, station.arm.instance, q)
        visualizer.ForcedPublish(visualizer_context)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    hole = station.box.frame_H.CalcPoseInWorld(plant_context).translation()
    meshcat.SetCameraPose(hole + np.array([0.35, 0.35, 0.25]), hole)
    page = meshcat.StaticHtml()
    title = f"{log.path.name}: episode {index} (seed {episode.seed}, {episode.info.get('outcome', '?')})"
    script = (
        "<script>const VT_OVERLAY = " + json.dumps(overlay) + ";\n"
        "document.title = " + json.dumps(title) + ";\n"
        "setInterval(() => {\n"  # the stage and F/T at the animation's time, under the title
        "  const t = viewer.animator.time; let row = VT_OVERLAY[0];\n"
        "  for (const r of VT_OVERLAY) { if (r[0] <= t + 1e-6) row = r; }\n"
        "  if (row) document.getElementById('vt-state').textContent =\n"
        "    `t = ${t.toFixed(2)} s   stage ${row[1]}   F/T force (N) ${row[2] ? row[2].join(', ') : '-'}`;\n"
        "}, 100);\n"
        "</script>\n"
        f'<div id="vt-title" style="position:fixed;left:8px;top:8px;font:13px sans-serif;color:#222;'
        f'background:#ffffffcc;padding:4px">{html.escape(title)}<br><span id="vt-state"></span></div>\n'
    )
    return page.replace("</body>", script + "</body>", 1)


def screenshot_frames(page, out_dir, chromium: str | None = None) -> tuple[dict[str, Path], list[str], float]:
    """The replay page ``page`` opened in headless Chromium (playwright, a dev dependency; ``chromium``: the
    browser's executable, default ``chromium`` on the PATH) and paused at its start and its end:
    ``out_dir/start.png`` and ``end.png``, the page's console errors, and the animation's length (s)."""
    import shutil

    from playwright.sync_api import sync_playwright

    chromium = chromium or shutil.which("chromium")
    if chromium is None:
        raise FileNotFoundError("replay frames: no chromium on the PATH (setup.sh installs Debian's as root)")
    errors, shots, out_dir = [], {}, Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=chromium, args=["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"]
        )
        tab = browser.new_page(viewport={"width": 800, "height": 600})
        tab.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        tab.on("pageerror", lambda e: errors.append(str(e)))
        tab.goto(Path(page).resolve().as_uri())
        tab.wait_for_function("typeof viewer !== 'undefined' && viewer.animator.actions.length > 0", timeout=30000)
        end = tab.evaluate("viewer.animator.pause(); Math.max(...viewer.animator.actions.map(a => a._clip.duration))")
        for name, t in (("start", 0.0), ("end", end)):
            tab.evaluate(f"viewer.animator.seek({t}); viewer.animator.display_progress({t})")
            tab.wait_for_timeout(400)
            shots[name] = out_dir / f"{name}.png"
            tab.screenshot(path=shots[name])
        browser.close()
    return shots, errors, end
