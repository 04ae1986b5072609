%YAML:1.0
---
image_width: 640
image_height: 480
camera_name: d435i
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 615.0, 0., 320.5, 0., 615.2, 240.1, 0., 0., 1. ]
distortion_model: plumb_bob
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0.05, -0.12, 0.001, -0.0005, 0.03 ]
