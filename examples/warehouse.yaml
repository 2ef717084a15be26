# ROS map_server map (trinary): the image is an obstacle map; harm comes from the scenario's threats
image: warehouse.pgm
mode: trinary
resolution: 0.5
origin: [-5.0, -4.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
