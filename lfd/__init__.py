"""Learning from demonstration over arrays of named signals: GMM/EM, GMR, impedance learning, SEDS."""
