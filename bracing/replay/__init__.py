"""Replay runs in meshcat: the arm, its brace surfaces, the target circle, the hand's path and the
normal brace forces, animated in time, as a self-contained HTML file or in a live viewer.

Symbols: q [rad] joint angles, f_n [N] normal brace forces, (n, d) a brace surface n·x = d with unit
normal n and offset d [m], p_h [m] the hand position, fps [1/s] the replay frame rate. Positions
are computed here by forward kinematics from q, so they are exact for the model.

Scene graph (meshcat paths, world z up, metres), one root per run, the roots side by side:

    /meshcat/<root>                 a static offset per run (the first run sits at the origin)
        arm/visuals/<geom>          the URDF visuals (pinocchio MeshcatVisualizer), animated
        hand_marker                 a small sphere whose position is p_h(t) in the run's frame
        hand_path/p<k>              pieces of the hand's path, each shown once the hand passed it
        target                      the target circle (a line loop)
        surface_<j>                 a thin plate on brace surface j (top face on n·x = d)
        brace_<j>                   at brace point j: a sphere and an arrow along n_j whose length
                                    is ``arrow_m_per_n`` · f_n,j(t) (drawn when the run has f_n)
        brace_target_<j>            a green disc at brace j's target b_j(t) of Eq. 24, when it
                                    moves (online or seek placement)
        label                       the run's label over a plate in the run's colour

A page carries only what it draws: every mesh file of the URDF visuals is read into vertices
and faces (:mod:`bracing.replay.meshes`; texture images only from the mesh's own folder), never
passed on as a file, and what a page may embed is capped. The static HTML holds meshcat's viewer
script, every mesh once (gzip, base64: a run and its twin, or both fingers of a gripper, share
one copy) and every scene command (msgpack, base64); it inflates the meshes and applies the
commands in order when the page loads: no server, no network, and meshcat's "Open Controls →
Animations" panel gives play / pause / reset and a time slider. The live viewer (:func:`serve`)
runs its own server process, which listens on 127.0.0.1 unless ``host`` names another address
and ends with this process.

The arm is loaded once per run by :func:`load_robot`, with the run's locked joints removed as
the simulation removed them; the kinematics and the drawing both use that model.
"""

from __future__ import annotations

from bracing.replay.html import ReplayView, scene_html, show, write_html
from bracing.replay.kinematics import (
    DEFAULT_FPS,
    ReplayFrames,
    ReplayRobot,
    load_robot,
    replay_frames,
    resample,
)
from bracing.replay.live import serve, start_server, stop_server
from bracing.replay.run import ReplayError, ReplayRun, as_replay_run
from bracing.replay.scene import ARROW_HEAD_M, ARROW_M_PER_N, build_scene, root_names
from bracing.replay.scene import ARROW_SHAFT_R_M as ARROW_SHAFT_R_M
from bracing.replay.scene import RUN_COLORS as RUN_COLORS

__all__ = [
    "ARROW_HEAD_M",
    "ARROW_M_PER_N",
    "DEFAULT_FPS",
    "ReplayError",
    "ReplayFrames",
    "ReplayRobot",
    "ReplayRun",
    "ReplayView",
    "as_replay_run",
    "build_scene",
    "load_robot",
    "replay_frames",
    "resample",
    "root_names",
    "scene_html",
    "serve",
    "show",
    "start_server",
    "stop_server",
    "write_html",
]
