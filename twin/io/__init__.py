"""Files: MCAP recordings, the recorder, replay, and viser recordings for the web viewer.

- :mod:`twin.io.recording`: the MCAP format of a recording, written and read back;
- :mod:`twin.io.recorder`: recording a running twin;
- :mod:`twin.io.runs`: headless runs as recordings and back;
- :mod:`twin.io.replay`: playing a recording back as a twin (on Zenoh and in the viewer);
- :mod:`twin.io.export`: a run as a viser scene recording, for ``web/``.
"""
