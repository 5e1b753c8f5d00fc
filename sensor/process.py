"""The sensor participant: ``berth sensor --run ID --connect ENDPOINT``.

It knows the scenario's ground truth (``messages.world``) and, at every sensor instant (``sensor.rate_hz``
on sim time), publishes the obstacles within ``sensor.range_m`` of the vessel on the run's ``obstacles`` key:
polygon at that sim time, velocity, kind. A hidden obstacle is revealed exactly when the distance from the
vessel's position (the sensor sits at the CO) to its polygon is at most the range; the first sighting of each
obstacle is a ``detection`` event. In lockstep it answers every sensor instant exactly once (a re-sent state
gets the same message again), so the run stays deterministic; a real sensor gateway can take its place.
"""
from __future__ import annotations

import logging

import numpy as np
import rerun as rr
import shapely
from shapely.geometry import Point, Polygon

from messages.participant import Participant, ParticipantArgs, serve
from messages.recording import COLORS, ENTITY
from messages.types import ObstacleTrack, Obstacles, VesselState
from messages.world import obstacle_polygon_at, obstacle_velocity_at

__all__ = ["SensorLoop", "main"]

_log = logging.getLogger("berth.sensor")


class SensorLoop:
    """Detections from states; needs only the scenario (and a recorder, when there is one)."""

    def __init__(self, scenario, recorder=None):
        self.recorder = recorder
        sc = scenario
        self.every = sc.steps_per_sensor
        self.range = sc.sensor.range_m
        self.obstacles = list(enumerate(sc.obstacles))
        self.seen: set[int] = set()
        self.last: Obstacles | None = None

    def detect(self, st: VesselState) -> tuple[Obstacles, list[int]]:
        """The obstacles within range at ``st`` and the ids seen for the first time."""
        here = Point(st.eta[0], st.eta[1])
        tracks, new = [], []
        for i, ob in self.obstacles:
            poly = obstacle_polygon_at(ob, st.t)
            if shapely.distance(here, Polygon(poly)) <= self.range:
                tracks.append(ObstacleTrack(step=st.step, t=st.t, id=i, polygon=poly,
                                            velocity=obstacle_velocity_at(ob, st.t), kind=ob.kind))
                if i not in self.seen:
                    self.seen.add(i)
                    new.append(i)
        return Obstacles(step=st.step, t=st.t, tracks=tuple(tracks)), new

    def on_state(self, st: VesselState, force: bool = False) -> tuple[Obstacles, list[int]] | None:
        """Detections at a sensor instant (or at any state when ``force``, in realtime)."""
        if not (force or st.step % self.every == 0):
            return None
        if self.last is not None and st.step <= self.last.step:
            return (self.last, []) if st.step == self.last.step else None
        msg, new = self.detect(st)
        self.last = msg
        rec = self.recorder
        if rec is not None:
            rec.set_time(st.t)
            rec.log(ENTITY.sensor_range, rr.LineStrips2D([here_circle(st.eta, self.range)], colors=[COLORS["sensor"]]))
            rec.log(ENTITY.sensor_detected, rr.Scalars(float(len(msg.tracks))))
            rec.maybe_flush(st.t)
        return msg, new


def here_circle(eta, r: float, n: int = 48) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, n + 1)
    return np.column_stack([eta[0] + r * np.cos(a), eta[1] + r * np.sin(a)])


def run_participant(p: Participant) -> int:
    loop = SensorLoop(p.scenario, p.recorder)
    states = p.bus.inbox(p.bus.keys.state, VesselState)  # every step's state: read here, no callback thread
    p.ready()
    _log.info("sensor ready: range %.0f m, every %d steps", loop.range, loop.every)
    for st in p.incoming(states):
        if not p.lockstep and loop.last is not None and st.step < loop.last.step + loop.every:
            continue
        out = loop.on_state(st, force=not p.lockstep)
        if out is None:
            continue
        msg, new = out
        for i in new:
            ob = p.scenario.obstacles[i]
            p.event(st.step, st.t, "detection", f"obstacle {i} ({ob.kind}) within {loop.range:g} m",
                    obstacle=i, obstacle_kind=ob.kind)
        p.bus.publish(p.bus.keys.obstacles, msg)
    return 0 if p.ended.is_set() else 3


def main(args: ParticipantArgs) -> int:
    """Join run ``args.run`` as the sensor and serve it until the run ends."""
    return serve(args, run_participant, _log)
