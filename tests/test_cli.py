"""The real CLI in a subprocess: render writes a PNG, bench prints its JSON, bad flags say why."""

import json
import os
import struct
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def hive(*args, check=True):
    return subprocess.run([sys.executable, os.path.join(ROOT, "hive.py"), *args], capture_output=True, text=True,
                          cwd=ROOT, check=check, timeout=300)


def test_render_writes_a_png(tmp_path):
    out = tmp_path / "w.png"
    r = hive("render", "--seed", "3", "--out", str(out), "--rays", "--steps", "2")
    assert "wrote" in r.stdout
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    w, h = struct.unpack(">II", data[16:24])
    assert (w, h) == (720, 720)


def test_bench_json_has_the_numbers():
    r = hive("bench", "--worlds", "8", "--ants", "3", "--steps", "3", "--warmup", "1", "--no-compile", "--json")
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["worlds"] == 8 and res["ants"] == 3
    assert res["env_steps_per_s"] > 0
    assert abs(res["agent_steps_per_s"] - 3 * res["env_steps_per_s"]) < 1e-6 * res["agent_steps_per_s"]


def test_bad_config_is_one_clear_sentence():
    r = hive("bench", "--worlds", "8", "--ants", "0", "--no-compile", check=False)
    assert r.returncode == 2
    assert "SimConfig.num_ants = 0 is invalid" in r.stderr
    assert "Traceback" not in r.stderr
