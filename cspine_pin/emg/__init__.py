"""EMG: envelopes (section 3.2.3), activation models (section 2.3.1), channel-to-muscle maps."""
