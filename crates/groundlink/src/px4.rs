//! PX4's flight modes as HEARTBEAT.custom_mode carries them (main mode in bits 16..24,
//! sub mode in bits 24..32), for displays.

/// `custom_mode` from PX4's main and sub mode.
pub fn custom_mode(main: u8, sub: u8) -> u32 {
    (u32::from(main) << 16) | (u32::from(sub) << 24)
}

/// "OFFBOARD", "AUTO.LAND", ... from `custom_mode`.
pub fn mode_name(custom_mode: u32) -> String {
    let main = ((custom_mode >> 16) & 0xff) as u8;
    let sub = ((custom_mode >> 24) & 0xff) as u8;
    let main_name = match main {
        1 => "MANUAL",
        2 => "ALTCTL",
        3 => "POSCTL",
        4 => "AUTO",
        5 => "ACRO",
        6 => "OFFBOARD",
        7 => "STABILIZED",
        8 => "RATTITUDE",
        0 => return "-".into(),
        _ => return format!("mode {main}.{sub}"),
    };
    if main != 4 {
        return main_name.into();
    }
    let sub_name = match sub {
        1 => "READY",
        2 => "TAKEOFF",
        3 => "LOITER",
        4 => "MISSION",
        5 => "RTL",
        6 => "LAND",
        8 => "FOLLOW",
        9 => "PRECLAND",
        _ => return format!("AUTO.{sub}"),
    };
    format!("AUTO.{sub_name}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_px4_modes() {
        assert_eq!(mode_name(custom_mode(6, 0)), "OFFBOARD");
        assert_eq!(mode_name(custom_mode(4, 6)), "AUTO.LAND");
        assert_eq!(mode_name(custom_mode(4, 3)), "AUTO.LOITER");
        assert_eq!(mode_name(0), "-");
        assert_eq!(mode_name(custom_mode(42, 1)), "mode 42.1");
    }
}
