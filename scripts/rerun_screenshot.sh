#!/usr/bin/env bash
# Screenshot of a Rerun recording in the web viewer, rendered by headless Chromium.
#
#   scripts/rerun_screenshot.sh RECORDING.rrd OUT.png [WAIT_SECONDS=60] [WIDTHxHEIGHT=1600x1000]
#
# Serves the recording with `rerun --serve-web` bound to 127.0.0.1 on free ports, opens the web
# viewer in headless Chromium (WebGL through SwiftShader, no GPU needed), waits WAIT_SECONDS of
# real time for the wasm viewer to load and draw, and saves a PNG through the DevTools protocol
# (over --remote-debugging-pipe, Python standard library only). Chromium's own
# `--screenshot --virtual-time-budget` fires before the viewer's wasm has started and gives a
# blank page, hence the real-time wait. Needs Debian's chromium (apt-get install chromium) or
# CHROMIUM=/path/to/chrome.
set -euo pipefail
if [ $# -lt 2 ]; then
  sed -n '4p' "$0" >&2
  exit 2
fi
rrd=$(realpath "$1")
out=$(realpath -m "$2")
wait_s=${3:-60}
size=${4:-1600x1000}
chrome=${CHROMIUM:-chromium}
[ -f "$rrd" ] || { echo "no recording at $rrd" >&2; exit 2; }
command -v "$chrome" >/dev/null || { echo "no $chrome (apt-get install chromium)" >&2; exit 2; }
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
set +u  # env.sh (colcon's setup) reads unset variables
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
set -u
tmp=$(mktemp -d)
export XDG_CONFIG_HOME="$tmp/config" XDG_DATA_HOME="$tmp/data"  # no analytics config in $HOME
read -r web grpc < <(python - <<'EOF'
import socket
socks = [socket.socket() for _ in range(2)]
for s in socks:
    s.bind(("127.0.0.1", 0))
print(*(s.getsockname()[1] for s in socks))
EOF
)
rerun --serve-web --bind 127.0.0.1 --web-viewer-port "$web" --port "$grpc" "$rrd" \
  >"$tmp/serve.log" 2>&1 &
server=$!
trap 'kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; rm -rf "$tmp"' EXIT
for _ in $(seq 100); do
  if curl -fs -o /dev/null "http://127.0.0.1:$web/"; then break; fi
  sleep 0.1
done
url="http://127.0.0.1:$web/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A$grpc%2Fproxy"
mkdir -p "$(dirname "$out")"
python - "$chrome" "$url" "$out" "$wait_s" "$size" "$tmp" <<'EOF'
"""Minimal DevTools-protocol client over Chromium's --remote-debugging-pipe (fds 3 and 4)."""
import base64, fcntl, json, os, subprocess, sys, time

chrome, url, out, wait_s, size, tmp = sys.argv[1:]
width, height = (int(v) for v in size.lower().split("x"))
to_chrome, from_chrome = os.pipe(), os.pipe()  # (read, write) pairs
high = [fcntl.fcntl(fd, fcntl.F_DUPFD, 20) for fd in (*to_chrome, *from_chrome)]
for fd in (*to_chrome, *from_chrome):
    os.close(fd)
chrome_in, our_out, our_in, chrome_out = high
os.dup2(chrome_in, 3)
os.dup2(chrome_out, 4)
flags = [
    "--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", f"--window-size={width},{height}",
    f"--user-data-dir={tmp}/chrome", "--remote-debugging-pipe", "about:blank",
]
with open(f"{tmp}/chrome.log", "w") as log:
    proc = subprocess.Popen([chrome, *flags], pass_fds=(3, 4), stdout=log, stderr=log)
for fd in (3, 4, chrome_in, chrome_out):
    os.close(fd)
reader = os.fdopen(our_in, "rb", buffering=0)
pending, next_id = b"", 0


def call(method, params=None, session=None):
    global pending, next_id
    next_id += 1
    msg = {"id": next_id, "method": method, "params": params or {}}
    if session:
        msg["sessionId"] = session
    os.write(our_out, json.dumps(msg).encode() + b"\0")
    while True:
        while b"\0" not in pending:
            chunk = reader.read(1 << 20)
            if not chunk:
                raise SystemExit(f"chromium closed the pipe (see {tmp}/chrome.log)")
            pending += chunk
        raw, pending = pending.split(b"\0", 1)
        reply = json.loads(raw)
        if reply.get("id") == next_id:
            if "error" in reply:
                raise SystemExit(f"{method}: {reply['error']}")
            return reply.get("result", {})


target = call("Target.createTarget", {"url": "about:blank"})["targetId"]
session = call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
call("Emulation.setDeviceMetricsOverride",
     {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False}, session)
call("Page.navigate", {"url": url}, session)
time.sleep(float(wait_s))
png = call("Page.captureScreenshot", {"format": "png"}, session)["data"]
with open(out, "wb") as f:
    f.write(base64.b64decode(png))
try:
    call("Browser.close")
except SystemExit:
    pass
proc.wait(timeout=20)
print(f"wrote {out} ({width}x{height}, after {wait_s} s)")
EOF
