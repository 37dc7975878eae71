"""The executive's tunables: cell-side distances, speeds and limits that are not part of a
scenario, the profile a run follows, and the presets ``sdi run`` applies.

``CellOptions`` holds the defaults (its fields are the normal insertion's values). ``Profile``
holds what differs between the normal insertion and the expedited one; ``CellOptions.profile``
chooses it once per run from the scenario (``variants.expedited``), so that no step asks which
one it is running. A cell file's ``[executive]`` table (``sdi_hw.config.executive``, validated
when the file is loaded) and the presets below set any of them: ``with_table``, ``run_options``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from sdi_hw.config.executive import ExecutiveTable, ProfileTable
from sdi_hw.config.task import Scenario


@dataclass(frozen=True)
class Profile:
    """What differs between the normal insertion and the expedited one (mm, s, mm/s)."""

    #: Height of the part's lower tip above the hole's rim at the approach pose.
    clearance_mm: float
    #: Distance of the lower tip from G along the floor at the approach (capped at half the
    #: floor).
    approach_offset_mm: float
    #: A regrasp chunk lasts at least this long (``CellOptions.regrasp_chunk_s``): fewer
    #: arm/gripper sync points in a fast regrasp.
    regrasp_chunk_s: float
    #: The contact searches cross the free stretch (all but the last ``search_margin_mm``
    #: before the expected contact) at this speed, guarded as the rest, which goes at the
    #: scenario's ``search_mm_s``: the press left by a trip grows with the speed at contact
    #: (~3.5 N per mm/s on the simulated card), the time of the free stretch does not need
    #: to. 0 = the whole search at ``search_mm_s``.
    search_fast_mm_s: float
    search_margin_mm: float
    #: The release opens the fingers at this speed (the cycle ends when they are open).
    release_mm_s: float
    #: Every arm move accelerates at the scenario's ``speeds.accel_mm_s2`` times this.
    accel_factor: float
    #: The regrasp (and a fixed-grasp tuck) as one stream (``CellOptions.regrasp_continuous``),
    #: else in chunks of ``regrasp_chunk_s``.
    regrasp_continuous: bool = False


#: The expedited profile: a shorter approach (less search before contact G), half as many
#: sync points in its regrasp, the searches' free stretch at 30 mm/s, the release at the 2F-85's
#: top speed, twice the acceleration. Its regrasp stays in chunks: the 50/50 at 32 deg/s was
#: measured so (the continuous stream was not tried at that rate).
EXPEDITED = Profile(
    clearance_mm=3.0,
    approach_offset_mm=4.0,
    regrasp_chunk_s=0.5,
    search_fast_mm_s=30.0,
    search_margin_mm=2.0,
    release_mm_s=150.0,
    accel_factor=2.0,
)


@dataclass(frozen=True)
class CellOptions:
    """Cell-side distances and limits that are not part of a scenario (mm, s, N)."""

    #: Height of the fingertips above the part's top edge before the edge search: the
    #: camera's error in the part's height (~0.2 mm on the simulated cell) with room to spare.
    edge_clearance_mm: float = 10.0
    #: How far past the expected top edge the search may go before it gives up.
    edge_search_extra_mm: float = 15.0
    #: Lift after the edge search, before opening the gripper around the part.
    edge_retract_mm: float = 5.0
    #: Opening beyond the part's thickness while the fingers go down around it: 5 mm a side
    #: for the part's place across its thickness (the camera's error and the holder's play).
    grasp_open_margin_mm: float = 10.0
    grasp_force_n: float = 40.0
    #: Dwell after the fingers report the object, before lifting: the grip force is still
    #: building when the 2F reports contact (on the simulated cell a lift at once let the card
    #: slip 1.5 mm down the pads, which then offsets every pose about G; ``sdi run`` uses
    #: 0.3 s, ``SETTLE_AND_RELIEVE``). 0 = none.
    grasp_settle_s: float = 0.0
    #: Finger speed of the grasp, the relief and (normal profile) the release.
    grip_speed_mm_s: float = 50.0
    #: Finger speed of the opening above the part's edge, nothing between the fingers (the
    #: 2F-85's top speed; clamped to the model's range).
    open_speed_mm_s: float = 150.0
    #: Lift out of the holder after grasping.
    lift_mm: float = 60.0
    #: Extra height (base +z) of the transit pose above the approach pose: the part's tip
    #: passes this much higher over the hole's rim than the approach's clearance.
    transit_mm: float = 30.0
    #: The normal profile's approach (``Profile.clearance_mm``, ``approach_offset_mm``); the
    #: clearance is also how far above the rim the approach first lifts the part out of the
    #: hole (a retry may start in it), and both size contact G's deadline, in either profile.
    clearance_mm: float = 10.0
    approach_offset_mm: float = 10.0
    #: How far past the expected contact a contact search may go.
    contact_extra_mm: float = 10.0
    #: The normal profile's fast stretch of the edge search and the contact searches
    #: (``Profile.search_fast_mm_s``, ``search_margin_mm``): the expedited profile's, which
    #: met its contacts at the search speed in every trial (the camera places the part and
    #: the hole to ~0.2 mm here, the arm to 0.1 mm). 0 = every search at ``search_mm_s``.
    search_fast_mm_s: float = 30.0
    search_margin_mm: float = 2.0
    #: After a contact guard trips, back off at this speed until the reading is down to the
    #: guard's threshold: on a stiff contact the guard's reaction time (a few 100 Hz samples)
    #: leaves a press several times the threshold (19 N for a 4 N guard on the simulated
    #: card), which every later pose computed from the contact would keep.
    relieve_mm_s: float = 1.0
    #: ... for at most this far (a press that does not relieve is a fault); 0 = no back-off
    #: (``sdi run`` uses 2 mm at 2 mm/s, ``SETTLE_AND_RELIEVE``).
    relieve_max_mm: float = 0.0
    #: Gripper force while the fingers slide over the part in regrasp (clamped to the model's
    #: range: 20 N is the 2F-85's least).
    regrasp_force_n: float = 20.0
    #: Opening beyond the last planned opening at release.
    release_margin_mm: float = 10.0
    retreat_mm: float = 40.0
    #: Downward press during the lego push-slide.
    push_press_mm: float = 1.0
    #: Force mode's damping in a force push (``force_mode_set_damping``: the share of the
    #: compliant speed lost per 2 ms; UR's default 0.005 lets a light contact ring).
    force_damping: float = 0.025
    #: A tuck whose planned openings spread wider than this (mm) opens the gripper along the
    #: arm's stream (the fixed-grasp tuck); otherwise the opening stays as the regrasp left it.
    tuck_open_tol_mm: float = 0.5
    #: Compliant tuck (a fixed-opening one, when the scenario sets
    #: ``thresholds.tuck_soft_force_n``): once the wrist force passes that soft limit the
    #: stream stops, the fingers open ``tuck_relief_mm`` more (the part's end B, no longer
    #: squeezed against finger #2, can slide towards its tip) and the tuck goes on from
    #: ``tuck_backoff_deg`` of θ before where it stopped; after ``tuck_relief_max_mm`` in all
    #: only ``max_force_n`` is left. (A B that sticks on finger #2 -- more pad friction than
    #: planned -- turns the tuck into a press of the cell into its receptacle.)
    tuck_relief_mm: float = 1.0
    tuck_relief_max_mm: float = 4.0
    tuck_backoff_deg: float = 2.0
    #: A regrasp chunk lasts at least this long, so the gripper (Modbus, ~10 ms a request)
    #: gets a new opening at a pace it can follow while the arm streams the chunk (the normal
    #: profile's regrasp, and the fixed-grasp tuck's chunks in either profile).
    regrasp_chunk_s: float = 0.25
    #: The regrasp (and a fixed-grasp tuck) as one continuous stream, the arm slaved to the
    #: opening the 2F reports (``streamed.follow_openings``), instead of chunks; the arm goes
    #: no further along the path than where the planned opening is the reported one plus
    #: ``follow_tol_mm``. 0: the arm steps with the fingers' 0.37 mm position counts; on the
    #: simulated card the wrist force's ripple was 3.2 N at 0, 7.6 N at 0.3 mm (the arm on
    #: the clock between counts, the fingers stepping: bench/regrasp_ab.py). The normal
    #: profile's; the expedited one has its own (``Profile.regrasp_continuous``). ``sdi run``
    #: streams (``CONTINUOUS_REGRASP``).
    regrasp_continuous: bool = False
    follow_tol_mm: float = 0.0
    #: Deadline for one camera result (the locator averages several frames at ~30 fps).
    vision_timeout_s: float = 5.0
    vision_max_age_s: float = 1.0
    #: Rotation of the sensor frame in the tool frame (rotation vector, rad).
    sensor_in_tool_rotvec: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: The expedited profile (``variants.expedited``).
    expedited: Profile = EXPEDITED

    def profile(self, sc: Scenario) -> Profile:
        """The profile a run of ``sc`` follows: ``expedited`` for ``variants.expedited``, else
        the normal one, made of the fields above (the release at the grip speed, the
        scenario's acceleration)."""
        if sc.variants.expedited:
            return self.expedited
        return Profile(
            clearance_mm=self.clearance_mm,
            approach_offset_mm=self.approach_offset_mm,
            regrasp_chunk_s=self.regrasp_chunk_s,
            search_fast_mm_s=self.search_fast_mm_s,
            search_margin_mm=self.search_margin_mm,
            release_mm_s=self.grip_speed_mm_s,
            accel_factor=1.0,
            regrasp_continuous=self.regrasp_continuous,
        )


def _set(table: ExecutiveTable | ProfileTable) -> dict[str, Any]:
    """The keys a table sets (the rest are None: keep what is there)."""
    return {f: getattr(table, f) for f in table.__struct_fields__ if getattr(table, f) is not None}


def with_table(opt: CellOptions, table: ExecutiveTable) -> CellOptions:
    """``opt`` with the keys ``table`` sets: a cell file's ``[executive]`` table, or a preset."""
    changes = _set(table)
    if table.expedited is not None:
        changes["expedited"] = replace(opt.expedited, **_set(table.expedited))
    return replace(opt, **changes)


# --- presets ------------------------------------------------------------------------------

#: A camera on the hand (``sdi_hw.executive.hand_camera``) sees a tag only from its view pose,
#: and the arm moves back from there (a 2–3 s move at the view speed) before the executive
#: checks the sighting's age, so a run accepts sightings 6 s old (the default, 1 s, is for a
#: camera that stays put); one sighting (the move to the view pose, the frames averaged, the
#: move back) may take 20 s.
HAND_CAMERA = ExecutiveTable(vision_max_age_s=6.0, vision_timeout_s=20.0)

#: A dwell of 0.3 s after the grasp reports the object, and after each contact guard a
#: back-off of up to 2 mm (both found needed on the simulated cell, ``docs/run.md``; ``sdi
#: run`` uses them on every cell). Backing off at 2 mm/s rather than 1 halves the back-off
#: after every contact guard (~0.5 s each on the expedited card: a 31–35 N press on a ~60 N/mm
#: contact); the guard's reaction then leaves the reading ~3 N further below the threshold
#: than at 1 mm/s (the contact eased by ~0.05 mm, not lost in any run seen).
SETTLE_AND_RELIEVE = ExecutiveTable(grasp_settle_s=0.3, relieve_max_mm=2.0, relieve_mm_s=2.0)


#: The regrasp as one stream, the arm slaved to the reported opening (session 16; the chunks
#: before): on the simulated card at 6 deg/s 11.6 s against the chunks' 18.7 s at 4 deg/s, the
#: wrist force's ripple 3.96 N against 5.16 N (``bench/regrasp_ab.py``).
CONTINUOUS_REGRASP = ExecutiveTable(regrasp_continuous=True)


def run_options(table: ExecutiveTable | None = None) -> CellOptions:
    """The options of ``sdi run``: the defaults, ``HAND_CAMERA``, ``SETTLE_AND_RELIEVE`` and
    ``CONTINUOUS_REGRASP``, then the keys the cell file's ``[executive]`` table sets."""
    opt = CellOptions()
    for t in (HAND_CAMERA, SETTLE_AND_RELIEVE, CONTINUOUS_REGRASP, table or ExecutiveTable()):
        opt = with_table(opt, t)
    return opt


@dataclass(frozen=True)
class ViewMotion:
    """How a camera on the hand goes to a view pose and back (``hand_camera.ViewingVision``)."""

    speed_m_s: float
    accel_m_s2: float
    #: Settling time after arriving at a view pose before frames count.
    settle_s: float


#: The hand camera's view moves: at the arm's configured maximum speed (0.25 m/s; nothing is
#: held or touched on these moves but the part in the hand), and 0.2 s to settle (the soft
#: weld of the simulated tool, and a real arm's vibration, settle within ~0.2 s).
HAND_CAMERA_VIEW = ViewMotion(speed_m_s=0.25, accel_m_s2=0.8, settle_s=0.2)
