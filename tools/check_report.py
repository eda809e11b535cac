"""Opens a campaign report (``report.html``) in headless Chromium and checks what a reader sees.

    python tools/check_report.py REPORT_DIR [--screenshot PNG]     (or: make check-report)

Checks: every image on the page loads (has pixels), and the page logs nothing to the console
(no script errors). Writes a screenshot of the first screen (1280 x 900 px) when asked. Debian's
``chromium`` is installed with apt-get when it is not on PATH (that needs root).

Exit status: 0 all good, 1 a broken image or a console message, 2 bad input (no report.html, no
browser).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

MARKER = "OFFROAD_REPORT_CHECK"
PROBE = (
    "<script>window.addEventListener('load',()=>{const im=[...document.images];"
    "const bad=im.filter(i=>!(i.complete&&i.naturalWidth>0)).map(i=>(i.getAttribute('alt')||'')+' '+"
    "(i.getAttribute('src')||'').slice(0,60));"
    f"console.log('{MARKER} '+JSON.stringify({{images:im.length,broken:bad}}));}});</script>"
)
CONSOLE = re.compile(r':CONSOLE[:(]\d+\)?\] "(.*)", source: (.*)$')


def browser() -> str:
    """Path of chromium, installed with apt-get when missing."""
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    if os.geteuid() != 0:
        raise SystemExit(
            "check_report: chromium is not installed and installing it needs root (apt-get install chromium)"
        )
    print("installing Debian's chromium (apt-get install chromium) ...", file=sys.stderr)
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    subprocess.run(
        ["apt-get", "install", "-y", "-q", "chromium"], check=True, env=env, stdout=subprocess.DEVNULL
    )
    return shutil.which("chromium") or "chromium"


def check(report_dir: Path, screenshot: Path | None = None, timeout_s: float = 120.0) -> dict:
    """Loads ``report_dir/report.html`` with a probe script beside it (so relative image paths
    resolve); returns ``{"images", "broken", "console"}``."""
    page = report_dir / "report.html"
    if not page.is_file():
        raise FileNotFoundError(f"{page}: no report.html (make one with `offroad-sim report RUN --out DIR`)")
    html = page.read_text(encoding="utf-8")
    probed = html.replace("</body>", PROBE + "</body>") if "</body>" in html else html + PROBE
    fd, tmp = tempfile.mkstemp(prefix=".check_", suffix=".html", dir=report_dir)
    shot = Path(tempfile.mkdtemp()) / "shot.png"
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(probed)
        cmd = [browser(), "--headless=new", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr", "--v=0",
               "--hide-scrollbars", "--window-size=1280,900", "--virtual-time-budget=10000",
               f"--screenshot={shot}", Path(tmp).resolve().as_uri()]  # fmt: skip
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    finally:
        os.unlink(tmp)
    result, console = None, []
    for line in done.stderr.splitlines():
        m = CONSOLE.search(line)
        if not m:
            continue
        if m.group(1).startswith(MARKER):
            result = json.loads(m.group(1)[len(MARKER) :])
        else:
            console.append(m.group(1))
    if result is None:
        raise RuntimeError(
            f"chromium did not finish loading {page} (exit {done.returncode}): {done.stderr[-800:]}"
        )
    if screenshot is not None and shot.exists():
        screenshot.parent.mkdir(parents=True, exist_ok=True)
        tmp_png = screenshot.with_suffix(".tmp.png")
        shutil.copyfile(shot, tmp_png)
        os.replace(tmp_png, screenshot)
    shutil.rmtree(shot.parent, ignore_errors=True)
    return {"images": result["images"], "broken": result["broken"], "console": console}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("report_dir", type=Path, help="a report folder (holds report.html)")
    p.add_argument("--screenshot", type=Path, default=None, help="write the first screen here (PNG)")
    args = p.parse_args(argv)
    try:
        res = check(args.report_dir, args.screenshot)
    except (FileNotFoundError, RuntimeError) as err:
        print(f"check_report: {err}", file=sys.stderr)
        return 2
    print(f"{args.report_dir / 'report.html'}: {res['images']} images, {len(res['broken'])} broken, "
          f"{len(res['console'])} console messages")  # fmt: skip
    for item in res["broken"]:
        print(f"  broken image: {item}")
    for msg in res["console"]:
        print(f"  console: {msg}")
    if args.screenshot is not None:
        print(f"wrote {args.screenshot}")
    return 1 if res["broken"] or res["console"] else 0


if __name__ == "__main__":
    sys.exit(main())
