# The back camera of a Nokia Lumia 1020 as Luxapose (lab11/vlc-localization,
# processing/phones/cameras/lumia_1020_back.py) describes it: focal length
# 5620 px, rolling-shutter line rate 47.54 kHz (21.035 us per row); the
# photos' EXIF exposure is 1/16667 s (60 us). No calibration was published:
# the principal point is the image centre and the lens is taken as
# distortion-free. Full-resolution frames stored portrait (4352 x 7712,
# with no EXIF orientation): the sensor's 7712 x 4352 rows turned a quarter
# clockwise, so that the stripes run down the stored image. The file says
# so (`stored_rotation`), and each frame is turned back as it is read.
image_width: 7712
image_height: 4352
camera_name: lumia_1020_back
camera_matrix:
  rows: 3
  cols: 3
  data: [5620.0, 0.0, 3855.5, 0.0, 5620.0, 2175.5, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [5620.0, 0.0, 3855.5, 0.0, 0.0, 5620.0, 2175.5, 0.0, 0.0, 0.0, 1.0, 0.0]
line_time: 2.1035e-5
exposure_time: 6.0e-5
stored_rotation: 90
