#!/usr/bin/env bash
# Renders a report.html in headless Chromium (Debian's `chromium`) and checks that every image
# of the strip and the confusion matrix loaded. Usage: scripts/check_report.sh OUTDIR/report.html [shot.png]
set -euo pipefail
html=$(realpath "$1")
shot=${2:-$(dirname "$html")/report-screenshot.png}
command -v chromium >/dev/null || { echo "chromium not found: run scripts/setup.sh (it installs Debian's chromium)"; exit 1; }
flags=(--headless --no-sandbox --disable-gpu --disable-quic --no-first-run --disable-background-networking
       --disable-component-update --disable-sync --user-data-dir="$(mktemp -d)")
# The DOM after load: count images that decoded (naturalWidth > 0) via a tiny script run at load.
probe=$(mktemp --suffix=.html)
cat > "$probe" <<HTML
<!doctype html><html><body><iframe id=f src="file://$html" style="width:1600px;height:1200px"></iframe>
<script>document.getElementById('f').onload=function(){var d=this.contentDocument,im=d.images,ok=0;
for(var i=0;i<im.length;i++)if(im[i].complete&&im[i].naturalWidth>0)ok++;
document.title='IMAGES '+ok+'/'+im.length+' ROWS '+d.querySelectorAll('#strip tr').length;}</script></body></html>
HTML
dom=$(chromium "${flags[@]}" --allow-file-access-from-files --virtual-time-budget=5000 --dump-dom "file://$probe" 2>/dev/null)
title=$(grep -o 'IMAGES [0-9]*/[0-9]* ROWS [0-9]*' <<<"$dom" || true)
chromium "${flags[@]}" --window-size=1400,1000 --screenshot="$shot" "file://$html" >/dev/null 2>&1 || true
echo "rendered: ${title:-nothing} (screenshot $shot)"
read -r _ frac _ rows <<<"$title"
ok=${frac%/*}; all=${frac#*/}
[[ -n "$ok" && "$ok" == "$all" && "$all" -gt 1 && "$rows" -gt 1 ]] || { echo "report did not render completely"; exit 1; }
