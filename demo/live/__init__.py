"""The live robot over the Lab Streaming Layer (mrfetch-live/1, docs/live.md); needs the extra `live`."""
