"""The camera: the EMVA 1288 sensor model and photon-transfer measurement."""
