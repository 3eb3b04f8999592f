"""The firmware's parameter set our SITL offers besides its own."""

from sim_bridge.sitl.firmware_params import firmware_params


def test_the_firmware_parameter_set_is_full_size_and_starts_with_format_version():
    params = firmware_params()
    assert len(params) > 1000
    assert params[0][0] == "FORMAT_VERSION"
    assert len({name for name, _, _ in params}) == len(params)
    assert all(len(name) <= 16 for name, _, _ in params)


def test_its_defaults_are_the_plane_models():
    values = {name: value for name, _, value in firmware_params()}
    assert (values["AIRSPEED_CRUISE"], values["ROLL_LIMIT_DEG"], values["WP_LOITER_RAD"]) == (22.0, 65.0, 80.0)
