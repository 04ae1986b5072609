family: tag36h11
rows: 6
cols: 6
tag_size_m: 0.04
spacing: 0.3
first_id: 0
