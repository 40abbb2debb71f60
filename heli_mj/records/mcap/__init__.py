"""MCAP run records that open in Foxglove.

One :class:`RunLogger` per run writes an `MCAP <https://mcap.dev>`_ file (compressed
chunks of about 1 MB, full summary and indexes) with these topics, all stamped with the
*simulation* time ``t`` in ns (``round(t * 1e9)``) as log and publish time:

===================  ==============================  =========  =========================
topic                schema                          encoding   rate
===================  ==============================  =========  =========================
``/heli/state``      ``heli_mj.State``               protobuf   every control period
``/heli/reference``  ``heli_mj.Reference``           protobuf   every control period
``/heli/command``    ``heli_mj.Command``             protobuf   every control period
``/ftc/estimate``    ``heli_mj.Estimate``            protobuf   every control period
``/fault``           ``heli_mj.Fault``               protobuf   every control period
``/controller``      ``heli_mj.Controller``          protobuf   every control period
``/tf``              ``foxglove.FrameTransforms``    protobuf   ``tf_rate_hz`` (100 Hz)
``/scene``           ``foxglove.SceneUpdate``        protobuf   1 Hz (the same entities)
``/camera``          ``foxglove.CompressedVideo``    protobuf   per video frame
                     or ``foxglove.CompressedImage``
``/log``             ``foxglove.Log``                protobuf   on :meth:`RunLogger.log`
===================  ==============================  =========  =========================

The scalar topics are flat protobuf messages of named ``double`` (and ``bool``) fields.
The first field is ``t`` (simulation time, s), so every field can be dragged into
Foxglove's Plot panel, e.g. ``/heli/state.elevation_deg``. Units are in the names
(``_rad``, ``_deg``, ``_rad_s``, ``_deg_s``). Inputs and faults are in V, forces in N.
Each channel's metadata also has the units, as ``{"units": "<JSON field -> unit>"}``
(Foxglove does not show channel metadata; ``read_summary`` and ``mcap info`` do). NaN,
e.g. an estimate not yet available, is kept and plots as a gap.

* ``/heli/state``: ``{elevation,pitch,travel}_{rad,deg}``,
  ``{elevation,pitch,travel}_rate_{rad,deg}_s`` (travel is 0 on plants without it) and
  the booleans ``stop_elevation``, ``stop_pitch`` (at a mechanical stop).
* ``/heli/reference``: the reference ``r``, with the same angle and rate fields as
  ``/heli/state``, so ``/heli/state.elevation_deg`` and ``/heli/reference.elevation_deg``
  plot together.
* ``/heli/command``: ``u_ctrl_*`` (the controller's output), ``u0_*`` (after the command
  path: DAC limit, slew, delay; equal to ``u_ctrl_*`` without one), ``ctrl_*`` (sent to
  the actuator, ``v = u0 + fa``), ``applied_*`` (``u = sat(v)``), ``force_*`` (rotor
  thrust: the MuJoCo actuator force, else ``K_f u``) and the booleans ``saturated_*``
  (``u != v``). ``*`` is ``front`` or ``back``.
* ``/ftc/estimate``: ``xhat_*`` and ``y_*`` (estimate and measurement, named like the
  state, rad and deg), ``fhat_front``, ``fhat_back``, ``s_1``, ``s_2``, ``eta_hat``.
* ``/fault``: ``fa_front``, ``fa_back`` (actuator fault), ``f0_front``, ``f0_back``
  (composite fault ``u - u0``).
* ``/controller``: the controller's declared signals (its ``signal_shapes``), one field
  per entry: ``name`` for a scalar, ``name_0``, ``name_1``, ... for a vector (and
  ``name_i_j`` for a matrix). The schema is built from the shapes when the logger opens
  (or at the first :meth:`RunLogger.write`, from the trajectory's ``signals``). A
  controller without signals has no ``/controller`` topic.

``/tf`` carries the chain ``world -> base -> travel -> arm -> heli`` (travel, elevation
and pitch joints) so the rig moves in the 3D panel (display frame ``world``). With a
MuJoCo model that has the video's camera ``track``, it also carries ``camera`` (parent
``travel``): the optical frame of the ``/camera`` images, whose ``frame_id`` is
``camera``. ``/tf`` is decimated to ``tf_rate_hz`` (default 100 Hz: every
``round(1 / (dt * tf_rate_hz))``-th control period, counted from row 0). ``/scene``
attaches box/cylinder/sphere primitives to those frames (``frame_locked``). It is sent
again once per simulated second so that seeking still shows them. The geometry comes
from the MuJoCo model when one is given (body poses and joint axes via
``mj_kinematics``, geoms of the visible groups 0-2). Otherwise it comes from
:data:`DEFAULT_GEOMETRY` with the arm length ``L_a`` of :mod:`heli_mj_controllers.params`.

A metadata record ``heli-mj`` (see :func:`default_metadata`) and attachments (model
XML, configuration, gains, scenario) are written when the logger opens, so even a file
whose run was interrupted carries them. :meth:`RunLogger.attach_layout` adds the
Foxglove layout of :mod:`heli_mj.records.foxglove_layout`. :meth:`RunLogger.log_events`
writes the run's events (:func:`heli_mj.records.events.run_events`) on ``/log``.

How messages are encoded and written (``write_path``)
------------------------------------------------------
The messages are real protobuf messages. Every schema is a ``FileDescriptorProto``
(:mod:`heli_mj.records.protobuf_rows`, or the ``foxglove_schemas_protobuf`` classes).
All four paths below write the same file, byte for byte (``tests/test_mcap_log.py``):

* ``"protobuf"``: each message is built with the protobuf library and written with
  ``mcap``'s public ``Writer.add_message``. This is the plain reference.
* ``"public"``: a whole block of rows is encoded at once with numpy (bytes proven equal
  to ``SerializeToString``), then ``Writer.add_message`` is called once per message.
* ``"chunk"``: the numpy-encoded block goes into the open chunk of the ``mcap`` writer
  in one step, through its private chunk builder (:mod:`heli_mj.records.mcap_blocks`).
* ``"auto"`` (the default): ``"chunk"`` where it is available, else ``"public"``.

``"chunk"`` is used only with the ``mcap`` versions it was tested with. Those are
pinned in ``pyproject.toml`` and listed in
:data:`heli_mj.records.mcap_blocks.TESTED_MCAP`; with any other version ``"auto"``
falls back to ``"public"``. It is the default because it is the only path cheap enough
for full-rate logging beside the compiled loop. A 20 s run at 1 kHz writes about
122,000 messages. Measured per message (CPU time, compression included, on a shared
2-core machine): 8-14 us for ``"protobuf"``, 6-9 us for ``"public"``, 0.6-1.3 us for
``"chunk"`` (0.6 without compression, about 0.8 with lz4, 0.9-1.3 with zstd). Alone it
gave 0.5-0.6 of bare ``mj_step`` in ``heli-mj bench``, short of the 0.70 target; with the
loop simulating the next block in a thread while a block is written
(:func:`heli_mj.loop.simulate.simulate`) the full-rate row reads 0.78 on a quiet 2-core
machine.
``python tools/mcap_speed.py`` measures all of it on the machine at hand.

Flushing: after each :meth:`RunLogger.write` the open chunk is finished and written
(``Writer.flush``). A process killed after that leaves every row written so far in
complete chunks, and :func:`read_summary` recovers them from a file that has no
summary. Chunks are compressed with ``compression``, ``"zstd"`` by default (the
smallest files: about 10 MB per 20 s run). Where logging time matters more than size,
``"lz4"`` takes about 40 % of zstd's compression time for files about 40 % larger, and
``"none"`` skips it (files about twice as large).

The package's modules, one concept each: :mod:`~heli_mj.records.mcap.topics` (topic
names, the flat scalar messages and their columns), :mod:`~heli_mj.records.mcap.kinematics`
(the ``/tf`` frames and ``/scene`` primitives, with
:mod:`~heli_mj.records.mcap.quaternions`), :mod:`~heli_mj.records.mcap.foxglove_messages`
(the ``/scene``, ``/log`` and ``/camera`` messages and their schemas),
:mod:`~heli_mj.records.mcap.writer` (:class:`RunLogger` and its write paths),
:mod:`~heli_mj.records.mcap.reader` (reading and recovering a file) and
:mod:`~heli_mj.records.mcap.metadata` (the ``heli-mj`` record). The names below are the
package's API.
"""

from __future__ import annotations

from .kinematics import CAMERA, CAMERA_FRAME, DEFAULT_GEOMETRY, FRAMES, RigGeometry
from .metadata import METADATA_NAME, default_metadata
from .reader import McapSummary, check_crcs, read_messages, read_summary
from .topics import (
    SCALAR_FIELDS,
    SCALAR_SPECS,
    TOPIC_CAMERA,
    TOPIC_COMMAND,
    TOPIC_CONTROLLER,
    TOPIC_ESTIMATE,
    TOPIC_FAULT,
    TOPIC_LOG,
    TOPIC_REFERENCE,
    TOPIC_SCENE,
    TOPIC_STATE,
    TOPIC_TF,
    TOPICS,
    controller_message,
)
from .writer import CHUNK_SIZE, COMPRESSIONS, LAYOUT_ATTACHMENT, WRITE_PATHS, RunLogger

__all__ = [
    "CAMERA",
    "CAMERA_FRAME",
    "CHUNK_SIZE",
    "COMPRESSIONS",
    "DEFAULT_GEOMETRY",
    "FRAMES",
    "LAYOUT_ATTACHMENT",
    "METADATA_NAME",
    "SCALAR_FIELDS",
    "SCALAR_SPECS",
    "TOPICS",
    "TOPIC_CAMERA",
    "TOPIC_COMMAND",
    "TOPIC_CONTROLLER",
    "TOPIC_ESTIMATE",
    "TOPIC_FAULT",
    "TOPIC_LOG",
    "TOPIC_REFERENCE",
    "TOPIC_SCENE",
    "TOPIC_STATE",
    "TOPIC_TF",
    "WRITE_PATHS",
    "McapSummary",
    "RigGeometry",
    "RunLogger",
    "check_crcs",
    "controller_message",
    "default_metadata",
    "read_messages",
    "read_summary",
]
