#!/usr/bin/env bash
# frsnet calibrate and predict --rectify on a real rig: OpenCV's own stereo-calibration sample (the Debian
# package opencv-doc, examples/data: 13 chessboard pairs, 640x480, grey). Fetches ~96 MB with apt-get download
# (the package registry), works in $1 (default /tmp/opencv_sample), writes the figure docs/img/opencv_sample_rectify.png.
#   bash scripts/opencv_sample_rig.sh [WORK_DIR]
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
FRSNET=${FRSNET:-$ROOT/.venv/bin/frsnet}
W=${1:-/tmp/opencv_sample}
mkdir -p "$W" && cd "$W"
[ -f opencv-doc.deb ] || { apt-get download opencv-doc && mv opencv-doc_*.deb opencv-doc.deb; }
[ -d x ] || dpkg-deb -x opencv-doc.deb x
D=x/usr/share/doc/opencv-doc/examples/data
mkdir -p left right
cp "$D"/left[0-9]*.jpg left/ && cp "$D"/right[0-9]*.jpg right/
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
"$FRSNET" calibrate left right --board 9x6 --square 25 --unit mm -o rig.yml
"$FRSNET" predict left/left03.jpg right/right03.jpg -o raw
"$FRSNET" predict left/left03.jpg right/right03.jpg -o rectified --rectify rig.yml
"$FRSNET" predict left/left03.jpg right/right03.jpg -o auto --rectify auto
"$ROOT/.venv/bin/python" - "$ROOT/docs/img/opencv_sample_rectify.png" <<'PY'
import sys
import numpy as np
from PIL import Image
rect = np.asarray(Image.open("rectified/left03_left_rect.png").convert("RGB"))
tiles = [rect, np.asarray(Image.open("rectified/left03_disp_color.png")), np.asarray(Image.open("raw/left03_disp_color.png"))]
fig = Image.fromarray(np.concatenate(tiles, 1))
fig.resize((fig.width * 2 // 3, fig.height * 2 // 3), Image.LANCZOS).save(sys.argv[1], optimize=True)
print(sys.argv[1])
PY
