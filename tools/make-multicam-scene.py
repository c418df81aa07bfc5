#!/usr/bin/env python3
"""Write assets/scenes/three-cameras.toml: the same table seen by three cameras (#30's synthetic
multi-camera scene). The World is the tag's frame: origin at the tag's centre on the table, z up.

  python3 tools/make-multicam-scene.py > assets/scenes/three-cameras.toml

Three cameras on three sides at different heights and tilts; a cup that stays, a box pushed across
the table, a bottle lifted and put down, and a hand (an occluder) passing close in front of camera
a, hiding the cup from it for part of the sequence. 90 frames at 30 fps.
"""
import math

FRAMES = 90


def lerp(a, b, t):
    return [a[i] + (b[i] - a[i]) * t for i in range(3)]


def path(f):
    return [[round(v, 5) for v in f(k / (FRAMES - 1))] for k in range(FRAMES)]


def smooth(t):
    return 0.5 - 0.5 * math.cos(math.pi * min(max(t, 0.0), 1.0))


cup = path(lambda t: [0.05, 0.12, 0.0])
box = path(lambda t: lerp([-0.15, -0.12, 0.0], [0.18, -0.05, 0.0], t))
# The bottle rises 12 cm between t = 0.25 and 0.5, is carried 10 cm, and is put down by t = 0.9.
def bottle(t):
    up = smooth((t - 0.25) / 0.25) - smooth((t - 0.7) / 0.2)
    return [0.2 - 0.1 * smooth((t - 0.4) / 0.4), 0.2, 0.12 * up]
# The hand and forearm: 0.45 m in front of camera a, sweeping across its line of sight to the cup.
def hand(t):
    s = min(max((t - 0.15) / 0.7, 0.0), 1.0)
    a = [-1.0, 0.0]
    cup_xy = [0.05, 0.12]
    d = [cup_xy[0] - a[0], cup_xy[1] - a[1]]
    n = math.hypot(*d)
    on = [a[0] + 0.45 * d[0] / n, a[1] + 0.45 * d[1] / n]
    across = [-d[1] / n, d[0] / n]
    off = -0.35 + 0.7 * s  # from out of a's view on one side to out of it on the other
    # Its bottom edge 0.27 m above the table: the 0.14 m card then spans camera a's line of sight
    # to the cup (0.34 m high at 0.45 m from the camera).
    return [on[0] + off * across[0], on[1] + off * across[1], 0.27]


def obj(track_id, label, w, h, rgb, p, extra=""):
    rows = ",\n  ".join(f"[{x}, {y}, {z}]" for x, y, z in p)
    return (f"[[object]]\ntrack_id = {track_id}\nlabel = \"{label}\"\nwidth_m = {w}\n"
            f"height_m = {h}\nrgb = {rgb}\n{extra}path = [\n  {rows},\n]\n")


print(f"""# Written by tools/make-multicam-scene.py (#30): `deskrange synth --scene THIS --out DIR` renders
# DIR/a, DIR/b and DIR/c, one camera each. The World is the tag's frame (origin at the tag's
# centre on the table, z up); each view's profile carries [world_from_camera] in it, and the tag
# is drawn on the table (`calibrate tag --world tag` on a view's background/empty.png gives it).
schema = "deskrange/scene@1"
name = "three-cameras"
frame_rate_hz = 30.0
frames = {FRAMES}

[camera]
width_px = 1280
height_px = 800
fx_px = 900.0
fy_px = 900.0
cx_px = 639.5
cy_px = 399.5
distortion = [0.0, 0.0, 0.0, 0.0, 0.0]

[workspace]
camera_height_m = 0.60
camera_tilt_deg = 30.0

[marker]
width_m = 0.10
distance_m = 0.55
lateral_m = -0.25
depth_m = 0.03

[render]
table_x_m = [-0.8, 0.8]
table_y_m = [-0.7, 0.7]
grid_m = 0.1

[tag]
family = "tag36h11"
id = 0
size_m = 0.10

[[view]]
name = "a"
position_m = [-1.0, 0.0]
yaw_deg = 0.0
camera_height_m = 0.55
camera_tilt_deg = 26.0

[[view]]
name = "b"
position_m = [0.1, -1.05]
yaw_deg = 90.0
camera_height_m = 0.75
camera_tilt_deg = 34.0

[[view]]
name = "c"
position_m = [0.95, -0.35]
yaw_deg = 160.0
camera_height_m = 0.50
camera_tilt_deg = 22.0
""")
print(obj(1, "cup", 0.08, 0.10, [200, 60, 50], cup))
print(obj(2, "box", 0.10, 0.07, [50, 150, 70], box))
print(obj(3, "bottle", 0.06, 0.16, [50, 90, 190], path(bottle)))
print(obj(9, "hand", 0.16, 0.14, [225, 180, 150], path(hand),
          'occluder = true\nin_views = ["a"]\n'), end="")
