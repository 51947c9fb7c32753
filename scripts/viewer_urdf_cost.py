"""Viewer update cost per frame: the viewer's batched FleetScene (one mesh node per part for the
whole fleet) against viser's ViserUrdf on assets/omnitwin.urdf (one per robot), medians, in one run.

    python scripts/viewer_urdf_cost.py      # from the repository's root; no browser needed
"""
import statistics, time, math
import numpy as np, viser, yourdfpy
from viser.extras import ViserUrdf
from twin.model.params import RobotParams
from twin.viewer.scene import FleetScene
from twin.ros.messages import JOINTS

def med(f, n=200):
    ts=[]
    for i in range(n):
        t=time.perf_counter(); f(i); ts.append(time.perf_counter()-t)
    return statistics.median(ts)

server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
urdf = yourdfpy.URDF.load("assets/omnitwin.urdf", load_meshes=True, build_scene_graph=True)
for n in (1, 10, 100):
    scene = FleetScene(server, [RobotParams()]*n, [f"r{i}" for i in range(n)], trail_length=0)
    q = np.zeros((n,5)); th=np.zeros((n,4)); xd=np.zeros((n,3))
    a = med(lambda i: scene.update(i*0.02, q+i*1e-3, th+i*0.01, xd))
    robots = [ViserUrdf(server, urdf, root_node_name=f"/urdf{k}_{n}") for k in range(n)]
    frames = [server.scene.add_frame(f"/urdf{k}_{n}", show_axes=False) for k in range(n)]
    def upd(i):
        for r, fr in zip(robots, frames):
            fr.position = (i*1e-3, 0, 0); fr.wxyz = (1,0,0,0)
            r.update_cfg(np.array([0.1*i, -0.1*i, i*0.01, i*0.01, i*0.01, i*0.01]))
    b = med(upd, 100 if n < 100 else 20)
    print(f"{n} robot(s): FleetScene.update {a*1e3:.3f} ms, ViserUrdf (one per robot) {b*1e3:.3f} ms per frame, ratio {b/a:.1f}")
server.stop()
