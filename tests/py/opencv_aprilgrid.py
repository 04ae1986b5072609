#!/usr/bin/env python3
"""Draws an AprilTag grid with OpenCV's aruco module (the `opencv-python-headless` wheel):
cv2.aruco.GridBoard over DICT_APRILTAG_36h11, 1-bit border, as a user would print one.
With --kalibr the ids follow Kalibr's aprilgrid numbering (id 0 bottom-left, counting
right, then upward); without it OpenCV's own (id 0 top-left, row by row).

Usage: opencv_aprilgrid.py OUT.png ROWS COLS TAG_M SPACING PX_PER_M MARGIN_PX [--kalibr]
Prints one JSON object: the image size, and the pixel of the top-left tag's top-left
black corner (the board frame's origin).
"""
import json
import sys

import cv2
import numpy as np

out, rows, cols = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
tag_m, spacing, px_per_m, margin = float(sys.argv[4]), float(sys.argv[5]), float(sys.argv[6]), int(sys.argv[7])
kalibr = "--kalibr" in sys.argv[8:]

if kalibr:
    ids = [(rows - 1 - r) * cols + c for r in range(rows) for c in range(cols)]
else:
    ids = list(range(rows * cols))
dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
board = cv2.aruco.GridBoard((cols, rows), tag_m, tag_m * spacing, dictionary, np.array(ids, dtype=np.int32))
w = round((cols * tag_m + (cols - 1) * tag_m * spacing) * px_per_m) + 2 * margin
h = round((rows * tag_m + (rows - 1) * tag_m * spacing) * px_per_m) + 2 * margin
img = board.generateImage((w, h), marginSize=margin, borderBits=1)
cv2.imwrite(out, img)
print(json.dumps({"width": w, "height": h, "origin_px": [margin, margin], "opencv": cv2.__version__}))
