"""HIDIO's learning system (scheduler, worker, discriminator, SAC). Not built yet: see the open issues #3 and #4."""
