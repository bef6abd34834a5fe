"""Imports a DreamToNav run.mcap with Rerun's own MCAP importer (the `rerun` CLI of the
`rerun-sdk` wheel: `rerun mcap convert`, then `rerun rrd print`) and checks that the viewer gets
the archetypes it draws: the dream frames and the photo as EncodedImage, their CameraInfo as
Pinhole, /tf (and /tf_static) as Transform3D, the plan's and trajectory's clouds as Points3D.

    python3 rerun_import.py RUN.mcap [--screenshot OUT.png]

Prints one JSON object: per entity, the archetypes Rerun made of it. Exits 1 when one expected is
missing or the import fails. With --screenshot, also opens the file in Rerun's viewer, headless
(needs a Vulkan driver, e.g. Debian's mesa-vulkan-drivers), and saves what it shows.
"""
import json
import os
import re
import subprocess
import sys
import tempfile

EXPECTED = {
    "/dreamtonav/dream/compressed": "EncodedImage",
    "/dreamtonav/dream/camera_info": "Pinhole",
    "/tf": "Transform3D",
    "/dreamtonav/plan/points": "Points3D",
    "/dreamtonav/trajectory/points": "Points3D",
}
WITH_SCENE = {
    "/dreamtonav/scene/compressed": "EncodedImage",
    "/dreamtonav/scene/camera_info": "Pinhole",
    "/tf_static": "Transform3D",
}


def rerun(*args):
    return subprocess.run([sys.executable, "-m", "rerun", *args], capture_output=True, text=True, timeout=600)


def main():
    path = sys.argv[1]
    with tempfile.TemporaryDirectory() as tmp:
        rrd = os.path.join(tmp, "run.rrd")
        r = rerun("mcap", "convert", path, "-o", rrd)
        if r.returncode != 0:
            print(json.dumps({"error": "rerun mcap convert failed", "stderr": r.stderr[-2000:]}))
            sys.exit(1)
        p = rerun("rrd", "print", rrd)
        if p.returncode != 0:
            print(json.dumps({"error": "rerun rrd print failed", "stderr": p.stderr[-2000:]}))
            sys.exit(1)
    made = {}
    for entity, columns in re.findall(r" - (/\S+) - data columns: \[([^\]]*)\]", p.stdout):
        for archetype in re.findall(r"([A-Za-z0-9_.]+):\w+", columns):
            made.setdefault(entity, set()).add(archetype)
    want = dict(EXPECTED)
    if "/dreamtonav/scene/compressed" in made:
        want.update(WITH_SCENE)
    missing = sorted(f"{e}: {a}" for e, a in want.items() if a not in made.get(e, set()))
    out = {"entities": {e: sorted(a) for e, a in sorted(made.items())}, "missing": missing}
    if "--screenshot" in sys.argv:
        shot = sys.argv[sys.argv.index("--screenshot") + 1]
        s = rerun(path, "--headless", "--screenshot-to", shot, "--window-size", "1600x1000", "--hide-welcome-screen")
        out["screenshot"] = shot if s.returncode == 0 and os.path.isfile(shot) else f"failed: {s.stderr[-500:]}"
    print(json.dumps(out))
    sys.exit(1 if missing else 0)


if __name__ == "__main__":
    main()
