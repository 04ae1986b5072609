target_type: 'aprilgrid'
tagCols: 6
tagRows: 6
tagSize: 0.04
tagSpacing: 0.3
numbering: bottom-left
tag_turn_deg: 180
