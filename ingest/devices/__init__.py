"""Camera back-ends behind one small device protocol (see ``ingest.devices.protocol``)."""
