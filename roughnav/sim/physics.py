"""Continuous-control physics: a sphere in the maze, pushed by acceleration actions.

Its own pybullet client holds the walls' collision boxes and the sphere, and nothing that is
rendered; rendering happens in a PanoramaRenderer's separate client (a client renders
slower with bodies it does not draw). Gravity is off and the sphere is kept in its plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roughnav.maze.core import MOVES, Maze
from roughnav.sim.quiet import connect_direct
from roughnav.sim.quiet import pybullet as p


@dataclass(frozen=True)
class PhysicsSettings:
    """Dynamics of the continuous variant (units: tiles, seconds, mass 1)."""

    agent_radius: float = 0.2
    """Radius of the sphere agent, in tiles."""
    acceleration: float = 6.0
    """Acceleration an action applies, in tiles/s^2."""
    linear_damping: float = 0.9
    """pybullet linear damping (velocity scales by (1 - d)^dt); caps speed near 2.6 tiles/s."""
    substeps: int = 6
    """Physics substeps per env step (the authors repeated each action for several frames)."""
    time_step: float = 1.0 / 60.0
    """Seconds per substep."""


#: The most children a pybullet compound collision shape keeps.
COMPOUND_CHILDREN = 16


def wall_boxes(maze: Maze) -> list[tuple[float, float, float, float]]:
    """Wall cells merged into horizontal runs: (centre x, centre y, half x, half y)."""
    boxes = []
    for r in range(maze.height):
        c = 0
        while c < maze.width:
            if not maze.walls[r, c]:
                c += 1
                continue
            start = c
            while c < maze.width and maze.walls[r, c]:
                c += 1
            cx = (start + c) / 2.0
            cy = maze.height - r - 0.5
            boxes.append((cx, cy, (c - start) / 2.0, 0.5))
    return boxes


class MazePhysics:
    """A sphere agent among the maze's walls; one step applies one action for substeps."""

    def __init__(self, maze: Maze, settings: PhysicsSettings | None = None) -> None:
        self.maze = maze
        self.settings = s = settings or PhysicsSettings()
        self._client = cid = connect_direct()
        p.setGravity(0, 0, 0, physicsClientId=cid)
        p.setTimeStep(s.time_step, physicsClientId=cid)
        boxes = wall_boxes(maze)
        # pybullet keeps only the first 16 children of a compound shape (a longer array is cut
        # without a word, leaving every wall run after the 16th without collision), so walls
        # go in chunks of 16 static bodies.
        for start in range(0, len(boxes), COMPOUND_CHILDREN):
            chunk = boxes[start : start + COMPOUND_CHILDREN]
            shape = p.createCollisionShapeArray(
                shapeTypes=[p.GEOM_BOX] * len(chunk),
                halfExtents=[[hx, hy, 1.0] for _, _, hx, hy in chunk],
                collisionFramePositions=[[cx, cy, 0.5] for cx, cy, _, _ in chunk],
                physicsClientId=cid,
            )
            p.createMultiBody(baseMass=0, baseCollisionShapeIndex=shape, physicsClientId=cid)
        sphere = p.createCollisionShape(p.GEOM_SPHERE, radius=s.agent_radius, physicsClientId=cid)
        self._z = 0.5
        self._agent = p.createMultiBody(
            baseMass=1.0,
            baseCollisionShapeIndex=sphere,
            basePosition=[1.5, 1.5, self._z],
            physicsClientId=cid,
        )
        p.changeDynamics(
            self._agent,
            -1,
            linearDamping=s.linear_damping,
            angularDamping=1.0,
            lateralFriction=0.0,
            restitution=0.0,
            physicsClientId=cid,
        )
        self._position = np.zeros(2)
        self._velocity = np.zeros(2)

    @property
    def position(self) -> np.ndarray:
        """World (x, y) of the agent."""
        return self._position.copy()

    @property
    def velocity(self) -> np.ndarray:
        """World (vx, vy) of the agent."""
        return self._velocity.copy()

    def reset(self, x: float, y: float) -> None:
        """Place the agent at rest at (x, y)."""
        cid = self._client
        p.resetBasePositionAndOrientation(
            self._agent, [x, y, self._z], [0, 0, 0, 1], physicsClientId=cid
        )
        p.resetBaseVelocity(self._agent, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        self._position[:] = (x, y)
        self._velocity[:] = 0.0

    def set_state(self, x: float, y: float, vx: float, vy: float) -> None:
        """Place the agent at (x, y) moving at (vx, vy): every step ends in such a planar
        reset, so a world given a saved step's state takes the same steps after it to the bit
        as the world that saved it (a resumed training run relies on this)."""
        self.reset(x, y)
        p.resetBaseVelocity(self._agent, [vx, vy, 0], [0, 0, 0], physicsClientId=self._client)
        self._velocity[:] = (vx, vy)

    def step(self, action: int) -> np.ndarray:
        """Accelerate in the action's grid direction for one env step; return (x, y)."""
        cid, s = self._client, self.settings
        dr, dc = MOVES[action]
        force = [dc * s.acceleration, -dr * s.acceleration, 0.0]
        for _ in range(s.substeps):
            pos, _ = p.getBasePositionAndOrientation(self._agent, physicsClientId=cid)
            p.applyExternalForce(self._agent, -1, force, pos, p.WORLD_FRAME, physicsClientId=cid)
            p.stepSimulation(physicsClientId=cid)
        pos, _ = p.getBasePositionAndOrientation(self._agent, physicsClientId=cid)
        vel, _ = p.getBaseVelocity(self._agent, physicsClientId=cid)
        # Planar reset: no drift out of the plane, no spin.
        p.resetBasePositionAndOrientation(
            self._agent, [pos[0], pos[1], self._z], [0, 0, 0, 1], physicsClientId=cid
        )
        p.resetBaseVelocity(self._agent, [vel[0], vel[1], 0], [0, 0, 0], physicsClientId=cid)
        self._position[:] = pos[:2]
        self._velocity[:] = vel[:2]
        return self.position

    def close(self) -> None:
        """Disconnect the physics client."""
        if self._client >= 0:
            p.disconnect(physicsClientId=self._client)
            self._client = -1

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
