"""Files: MCAP recordings, the recorder, replay, viser recordings for the web viewer, Foxglove and ROS 2.

- :mod:`twin.io.recording`: the MCAP format of a recording, written and read back;
- :mod:`twin.io.recorder`: recording a running twin;
- :mod:`twin.io.runs`: headless runs as recordings and back;
- :mod:`twin.io.replay`: playing a recording back as a twin (on Zenoh and in the viewer);
- :mod:`twin.io.export`: a run as a viser scene recording, for ``web/``;
- :mod:`twin.io.foxglove`: the twin in Foxglove's schemas (``/tf``, ``/scene``, ``/trails``, plots),
  :mod:`twin.io.foxglove_live` the same live on Foxglove's websocket, :mod:`twin.io.foxglove_layout`
  a layout for them;
- :mod:`twin.io.rosbag`: recordings as ROS 2 bags; :mod:`twin.io.convert`: older recordings rewritten.
"""
