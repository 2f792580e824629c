# Integration tests: real processes on a private TIDAL_DOMAIN.
