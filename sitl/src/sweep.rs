//! `plumb-sitl sweep`: a grid of runs, their limits and the pass/fail tables.

use plumb_firmware::params::{ParamError, ParamId};

/// A core parameter override `NAME = VALUE`, checked against the parameter table. `PLB_CTRL` is
/// refused: the controller is its own axis (`--controller`, `controllers = [...]`).
pub fn param_override(name: &str, value: &str) -> Result<(ParamId, f32), String> {
    let id = ParamId::from_name(name).ok_or_else(|| format!("no core parameter is named {name:?}"))?;
    if id == ParamId::PLB_CTRL {
        return Err("PLB_CTRL is set by the controller, not by a parameter override".into());
    }
    let v: f32 = value.parse().map_err(|_| format!("{name} = {value:?}: not a number"))?;
    check_param(id, v)?;
    Ok((id, v))
}

/// `value` against `id`'s row of the table, with the range in the message.
pub fn check_param(id: ParamId, value: f32) -> Result<(), String> {
    let info = id.info();
    info.check(value).map_err(|e| {
        let why = match e {
            ParamError::OutOfRange => {
                format!("outside [{}, {}] {}", info.min, info.max, info.unit).trim_end().into()
            }
            ParamError::NotInteger => "must be an integer".into(),
            ParamError::NotFinite => "must be finite".into(),
            other => format!("{other:?}"),
        };
        format!("{} = {value}: {why}", info.name)
    })
}
