//! The tabled shape parameters of the tool classes (instances 0–3; see `sim::MAX_INSTANCES`
//! for the blends beyond), in metres and kg/m³.

use super::{PLASTIC, STEEL, WOOD};

/// Screwdriver: handle length and radius, optional mid-handle bulge, shaft length and radius.
#[derive(Clone)]
pub(super) struct Screwdriver {
    pub(super) handle_len: f64,
    pub(super) handle_radius: f64,
    pub(super) bulge: f64,
    pub(super) shaft_len: f64,
    pub(super) shaft_radius: f64,
    pub(super) handle_density: f64,
}

pub(super) const SCREWDRIVERS: [Screwdriver; 4] = [
    Screwdriver {
        handle_len: 0.095,
        handle_radius: 0.0135,
        bulge: 0.0,
        shaft_len: 0.100,
        shaft_radius: 0.003,
        handle_density: PLASTIC,
    },
    Screwdriver {
        handle_len: 0.080,
        handle_radius: 0.012,
        bulge: 0.0,
        shaft_len: 0.075,
        shaft_radius: 0.0025,
        handle_density: PLASTIC,
    },
    Screwdriver {
        handle_len: 0.110,
        handle_radius: 0.015,
        bulge: 0.001,
        shaft_len: 0.150,
        shaft_radius: 0.0035,
        handle_density: WOOD,
    },
    Screwdriver {
        handle_len: 0.100,
        handle_radius: 0.013,
        bulge: 0.002,
        shaft_len: 0.125,
        shaft_radius: 0.003,
        handle_density: PLASTIC,
    },
];

/// Hammer: handle length and half-width (y) / half-height (z) at the grip, head length
/// (y), width (x) and height (z).
#[derive(Clone)]
pub(super) struct Hammer {
    pub(super) handle_len: f64,
    pub(super) half_width: f64,
    pub(super) half_height: f64,
    pub(super) taper: f64,
    pub(super) head_len: f64,
    pub(super) head_w: f64,
    pub(super) head_h: f64,
}

pub(super) const HAMMERS: [Hammer; 4] = [
    Hammer {
        handle_len: 0.280,
        half_width: 0.014,
        half_height: 0.011,
        taper: 0.85,
        head_len: 0.110,
        head_w: 0.026,
        head_h: 0.026,
    },
    Hammer {
        handle_len: 0.250,
        half_width: 0.013,
        half_height: 0.010,
        taper: 0.9,
        head_len: 0.100,
        head_w: 0.024,
        head_h: 0.024,
    },
    Hammer {
        handle_len: 0.330,
        half_width: 0.016,
        half_height: 0.0125,
        taper: 0.8,
        head_len: 0.130,
        head_w: 0.030,
        head_h: 0.030,
    },
    Hammer {
        handle_len: 0.300,
        half_width: 0.015,
        half_height: 0.011,
        taper: 0.7,
        head_len: 0.120,
        head_w: 0.028,
        head_h: 0.028,
    },
];

/// Brush: handle length, half-width, half-height; block length (x), width (y), height (z).
#[derive(Clone)]
pub(super) struct Brush {
    pub(super) handle_len: f64,
    pub(super) half_width: f64,
    pub(super) half_height: f64,
    pub(super) block_len: f64,
    pub(super) block_w: f64,
    pub(super) block_h: f64,
}

pub(super) const BRUSHES: [Brush; 4] = [
    Brush {
        handle_len: 0.120,
        half_width: 0.013,
        half_height: 0.010,
        block_len: 0.110,
        block_w: 0.045,
        block_h: 0.040,
    },
    Brush {
        handle_len: 0.100,
        half_width: 0.011,
        half_height: 0.009,
        block_len: 0.090,
        block_w: 0.040,
        block_h: 0.035,
    },
    Brush {
        handle_len: 0.150,
        half_width: 0.015,
        half_height: 0.011,
        block_len: 0.130,
        block_w: 0.055,
        block_h: 0.045,
    },
    Brush {
        handle_len: 0.135,
        half_width: 0.012,
        half_height: 0.0095,
        block_len: 0.100,
        block_w: 0.050,
        block_h: 0.038,
    },
];

/// Dustpan: pan depth (x), width (y), back-wall height, front height of the side walls,
/// wall thickness; handle length, half-width, half-height.
#[derive(Clone)]
pub(super) struct Dustpan {
    pub(super) depth: f64,
    pub(super) width: f64,
    pub(super) back_h: f64,
    pub(super) front_h: f64,
    pub(super) wall: f64,
    pub(super) handle_len: f64,
    pub(super) half_width: f64,
    pub(super) half_height: f64,
}

pub(super) const DUSTPANS: [Dustpan; 4] = [
    Dustpan {
        depth: 0.170,
        width: 0.210,
        back_h: 0.060,
        front_h: 0.012,
        wall: 0.005,
        handle_len: 0.120,
        half_width: 0.013,
        half_height: 0.010,
    },
    Dustpan {
        depth: 0.150,
        width: 0.180,
        back_h: 0.050,
        front_h: 0.010,
        wall: 0.005,
        handle_len: 0.100,
        half_width: 0.012,
        half_height: 0.009,
    },
    Dustpan {
        depth: 0.200,
        width: 0.240,
        back_h: 0.070,
        front_h: 0.015,
        wall: 0.006,
        handle_len: 0.150,
        half_width: 0.014,
        half_height: 0.011,
    },
    Dustpan {
        depth: 0.160,
        width: 0.230,
        back_h: 0.055,
        front_h: 0.008,
        wall: 0.0045,
        handle_len: 0.140,
        half_width: 0.012,
        half_height: 0.0095,
    },
];

/// Spoon: bowl half-width (y), elongation (x / y), depth, wall; handle length, half-width
/// at the end, half-thickness.
#[derive(Clone)]
pub(super) struct Spoon {
    pub(super) bowl_half_width: f64,
    pub(super) elongation: f64,
    pub(super) bowl_depth: f64,
    pub(super) wall: f64,
    pub(super) handle_len: f64,
    pub(super) half_width: f64,
    pub(super) half_thickness: f64,
    pub(super) density: f64,
}

pub(super) const SPOONS: [Spoon; 4] = [
    Spoon {
        bowl_half_width: 0.021,
        elongation: 1.5,
        bowl_depth: 0.012,
        wall: 0.004,
        handle_len: 0.130,
        half_width: 0.0075,
        half_thickness: 0.003,
        density: STEEL,
    },
    Spoon {
        bowl_half_width: 0.018,
        elongation: 1.4,
        bowl_depth: 0.010,
        wall: 0.004,
        handle_len: 0.110,
        half_width: 0.0065,
        half_thickness: 0.0028,
        density: STEEL,
    },
    Spoon {
        bowl_half_width: 0.024,
        elongation: 1.3,
        bowl_depth: 0.015,
        wall: 0.005,
        handle_len: 0.170,
        half_width: 0.009,
        half_thickness: 0.0045,
        density: WOOD,
    },
    Spoon {
        bowl_half_width: 0.020,
        elongation: 1.7,
        bowl_depth: 0.011,
        wall: 0.004,
        handle_len: 0.150,
        half_width: 0.0080,
        half_thickness: 0.0032,
        density: STEEL,
    },
];

crate::sim::blendable!(Screwdriver {
    handle_len, handle_radius, bulge, shaft_len, shaft_radius,
} keep { handle_density });
crate::sim::blendable!(Hammer {
    handle_len, half_width, half_height, taper, head_len, head_w, head_h,
} keep {});
crate::sim::blendable!(Brush {
    handle_len, half_width, half_height, block_len, block_w, block_h,
} keep {});
crate::sim::blendable!(Dustpan {
    depth, width, back_h, front_h, wall, handle_len, half_width, half_height,
} keep {});
crate::sim::blendable!(Spoon {
    bowl_half_width, elongation, bowl_depth, wall, handle_len, half_width, half_thickness,
} keep { density });
