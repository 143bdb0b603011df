image_width: 2048
image_height: 1536
camera_name: mindvision_ub300
camera_matrix:
  rows: 3
  cols: 3
  data: [1100.0, 0.0, 1023.5, 0.0, 1100.0, 767.5, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.08, 0.012, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [1100.0, 0.0, 1023.5, 0.0, 0.0, 1100.0, 767.5, 0.0, 0.0, 0.0, 1.0, 0.0]
line_time: 1.85e-5
exposure_time: 2.0e-5
