"""vt-mcap on a small recorded log: each command produces what it promises."""

import json

import cv2

from sims.mcap_cli import main


def test_info(recorded, capsys):
    assert main(["info", str(recorded[0])]) == 0
    out = capsys.readouterr().out
    assert "duration:  1.000 s" in out
    assert "/ft/wrench" in out and "vt_drake.Wrench" in out and "1000 msgs" in out
    assert "/camera/rgb" in out and "foxglove.RawImage" in out and "20.0 Hz" in out
    assert "0: seed 4" in out and "version.drake: 1.51.1" in out


def test_cat_json_lines_with_time_filter(recorded, capsys):
    assert main(["cat", str(recorded[0]), "/robot/ee", "--start", "0.5", "--end", "0.6"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [round(line["t"], 3) for line in lines] == [round(0.5 + 0.005 * i, 3) for i in range(21)]
    assert len(lines[0]["data"]["position"]) == 3
    assert main(["cat", str(recorded[0]), "/camera/rgb", "--limit", "2"]) == 0
    images = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(images) == 2 and images[0]["data"]["image"] == [128, 128, 3]  # summarised, not dumped


def test_frames_png_and_mp4(recorded, tmp_path, capsys):
    out = tmp_path / "frames"
    assert main(["frames", str(recorded[0]), "--out", str(out), "--start", "0.2", "--end", "0.4", "--mp4"]) == 0
    pngs = sorted(out.glob("*.png"))
    assert len(pngs) == 5  # 0.2, 0.25, ..., 0.4
    assert cv2.imread(str(pngs[0])).shape == (128, 128, 3)
    video = cv2.VideoCapture(str(out / "frames.mp4"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == 5
    assert main(["frames", str(recorded[0]), "--out", str(out / "depth"), "--topic", "/camera/depth"]) == 0
    assert len(list((out / "depth").glob("*.png"))) == 21


def test_plot(recorded, tmp_path):
    path = tmp_path / "episode.png"
    assert main(["plot", str(recorded[0]), "--out", str(path)]) == 0
    image = cv2.imread(str(path))
    assert image is not None and image.shape[0] > 400


def test_errors_name_the_file(tmp_path, recorded, capsys):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"garbage")
    assert main(["info", str(bad)]) == 2
    assert "bad.mcap: not an MCAP file" in capsys.readouterr().err
    assert main(["cat", str(recorded[0]), "/nope"]) == 2
    assert "no topic '/nope'" in capsys.readouterr().err
