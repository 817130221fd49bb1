"""The README's "From Python" example runs as written, from the repository's
root, with the installed package, and prints the figures it promises."""

import re
import subprocess
import sys

from support import REPO


def readme_example():
    text = (REPO / "README.md").read_text()
    section = text.split("## From Python", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) == 1, "the section has one Python block"
    return blocks[0]


def test_the_readme_example_runs():
    done = subprocess.run([sys.executable, "-c", readme_example()], cwd=REPO,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    out = done.stdout
    assert out.count("moved ") == 2, out
    # The KITTI devkit's published figure for ORB-SLAM2 stereo on 00.
    assert "t_rel 0.70 %" in out, out
    assert re.search(r"ATE after SE\(3\) alignment \d+\.\d\d m", out), out
    sigma = float(re.search(r"position sigma at the last frame ([\d.]+) m", out).group(1))
    assert sigma > 0, out
