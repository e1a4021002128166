"""Open a ``distill report`` page in headless Chromium and check that it renders as a page from the file system:

    python scripts/check_report_browser.py DIR [--screenshot PNG] [--chromium PATH]

DIR is a report folder (DIR/index.html). Two Chromium runs: one on a copy of the page with a small inline probe
script first in its <head> (it records console.error calls and error events, resources that did not load among
them, and after the load event, for every <img>, whether it decoded and its natural size, and every link or source
that leaves the folder) whose DOM ``--dump-dom`` prints; one on the page itself for the screenshot. Both log the
console to stderr (``--enable-logging=stderr --v=0``): a console line, a resource that did not load, an uncaught
exception or an image without a natural size fails the check. Prints what it measured, as JSON on the last line;
exit 0 when every image loaded, no error was logged and nothing left the folder, else 1.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

PROBE_ID = "distill-report-probe"
# goes first in <head>: records console.error calls and error events (scripts, and resources such as an <img> that
# did not load: those reach window only in the capture phase), then after the load event writes what it measured
PROBE = """<script>
var __probe = {errors: []};
(function () {
  var err = console.error;
  console.error = function () {
    __probe.errors.push("console.error: " + Array.prototype.join.call(arguments, " "));
    return err.apply(console, arguments);
  };
  window.addEventListener("error", function (e) {
    var t = e.target || {};
    __probe.errors.push(t.tagName ? ("load failed: <" + t.tagName.toLowerCase() + "> " + (t.src || t.href))
                                  : ("error: " + e.message));
  }, true);
})();
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images);
  var out = {images: imgs.map(function (i) {
      return {src: i.getAttribute("src"), complete: i.complete, w: i.naturalWidth, h: i.naturalHeight}; }),
    external: [], errors: __probe.errors, title: document.title, height: document.documentElement.scrollHeight};
  var attrs = document.querySelectorAll("[src], [href]");
  for (var k = 0; k < attrs.length; k++) {
    var v = attrs[k].getAttribute("src") || attrs[k].getAttribute("href") || "";
    if (/^[a-z][a-z0-9+.-]*:/i.test(v) || v.indexOf("//") === 0) { out.external.push(v); }
  }
  var pre = document.createElement("pre");
  pre.id = "PROBE_ID";
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>""".replace("PROBE_ID", PROBE_ID)
# Chromium's log lines (--enable-logging=stderr) of the page's console ("...:INFO:CONSOLE:12] "message", source:
# file:///... (12)", older builds "CONSOLE(12)]") and of failed loads. A report page has no script of its own, so
# any console line is the browser's complaint (the probe itself writes none).
CONSOLE = re.compile(r"CONSOLE[:(]\d+|Uncaught|Failed to load resource|net::ERR_")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run",
         "--disable-extensions", "--disable-sync", "--hide-scrollbars", "--enable-logging=stderr", "--v=0",
         "--window-size=1280,2000", "--virtual-time-budget=10000")


def find_chromium(given: str | None = None) -> str | None:
    for name in ([given] if given else []) + ["chromium", "chromium-browser", "google-chrome", "chrome"]:
        exe = shutil.which(name) if name else None
        if exe:
            return exe
    return None


def _run(exe: str, args: list[str], profile: Path, timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run([exe, *FLAGS, f"--user-data-dir={profile}", *args], capture_output=True, text=True,
                          timeout=timeout)


def console_errors(stderr: str) -> list[str]:
    """The console errors and failed loads among Chromium's log lines."""
    return [ln.strip() for ln in stderr.splitlines() if CONSOLE.search(ln)]


def check(folder: Path, screenshot: Path | None = None, chromium: str | None = None, timeout: float = 120.0) -> dict:
    """Measure the page ``folder/index.html`` in headless Chromium; the returned dict says what was found and
    ``ok``."""
    exe = find_chromium(chromium)
    if exe is None:
        raise FileNotFoundError("no chromium on PATH (apt-get install chromium)")
    folder = Path(folder).resolve()
    index = folder / "index.html"
    if not index.is_file():
        raise FileNotFoundError(index)
    with tempfile.TemporaryDirectory(prefix="report-browser-") as tmp:
        tmp = Path(tmp)
        probed = tmp / "page"
        shutil.copytree(folder, probed)
        page = (probed / "index.html").read_text(encoding="utf-8")
        (probed / "index.html").write_text(page.replace("<head>", "<head>\n" + PROBE, 1), encoding="utf-8")
        dump = _run(exe, ["--dump-dom", (probed / "index.html").as_uri()], tmp / "profile1", timeout)
        m = re.search(rf'<pre id="{PROBE_ID}">(.*?)</pre>', dump.stdout, re.S)
        import html as _html

        probe = json.loads(_html.unescape(m.group(1))) if m else None
        errors = console_errors(dump.stderr) + (probe["errors"] if probe else [])
        shot_errors: list[str] = []
        if screenshot is not None:
            screenshot = Path(screenshot).resolve()
            screenshot.parent.mkdir(parents=True, exist_ok=True)
            shot = _run(exe, [f"--screenshot={screenshot}", index.as_uri()], tmp / "profile2", timeout)
            shot_errors = console_errors(shot.stderr)
    images = probe["images"] if probe else []
    broken = [i["src"] for i in images if not i["complete"] or not i["w"] or not i["h"]]
    result = {
        "page": str(index), "chromium": exe, "probe_ran": probe is not None, "title": probe and probe["title"],
        "page_height_px": probe and probe["height"], "images": len(images),
        "images_loaded": len(images) - len(broken), "broken_images": broken,
        "image_sizes": {i["src"]: f"{i['w']}x{i['h']}" for i in images},
        "external": probe["external"] if probe else [], "console_errors": errors + shot_errors,
        "screenshot": str(screenshot) if screenshot is not None and screenshot.is_file() else None,
    }
    result["ok"] = bool(probe is not None and not broken and not result["external"] and not result["console_errors"]
                        and (screenshot is None or result["screenshot"]))
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Check a distill report page in headless Chromium.")
    ap.add_argument("folder", type=Path, help="the report folder (holds index.html)")
    ap.add_argument("--screenshot", type=Path, default=None, help="also write a 1280-px-wide screenshot here")
    ap.add_argument("--chromium", default=None, help="the browser to run (default: chromium on PATH)")
    args = ap.parse_args(argv)
    try:
        res = check(args.folder, args.screenshot, args.chromium)
    except (FileNotFoundError, subprocess.TimeoutExpired) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"{res['page']}: {res['images_loaded']}/{res['images']} images loaded, {len(res['broken_images'])} broken, "
          f"{len(res['console_errors'])} console errors, {len(res['external'])} external references, page "
          f"{res['page_height_px']} px high" + (f", screenshot {res['screenshot']}" if res["screenshot"] else ""))
    for line in res["console_errors"]:
        print(f"  console: {line}")
    for src in res["broken_images"]:
        print(f"  broken image: {src}")
    print(json.dumps(res))
    return 0 if res["ok"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
