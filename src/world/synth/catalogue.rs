//! The catalogue the houses are furnished from: colours, object categories and the room
//! types with what each typically holds.

/// Colour words and their sRGB under neutral light.
pub const COLOURS: &[(&str, [u8; 3])] = &[
    ("red", [200, 40, 40]),
    ("blue", [40, 80, 200]),
    ("green", [40, 160, 60]),
    ("yellow", [230, 210, 50]),
    ("white", [235, 235, 235]),
    ("black", [30, 30, 30]),
    ("brown", [130, 80, 40]),
    ("grey", [128, 128, 128]),
    ("orange", [240, 140, 30]),
    ("purple", [130, 50, 160]),
    ("pink", [240, 150, 190]),
];

pub(super) fn colour_rgb(name: &str) -> [u8; 3] {
    COLOURS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, c)| *c)
        .unwrap_or([128, 128, 128])
}

pub(super) struct Category {
    pub(super) name: &'static str,
    /// Half width and half height in metres.
    pub(super) half: [f64; 2],
    /// Height of the centre above the floor.
    pub(super) z: f64,
    pub(super) has_size: bool,
    pub(super) has_shape: bool,
    pub(super) colours: &'static [&'static str],
}

pub(super) const fn cat(
    name: &'static str,
    half: [f64; 2],
    z: f64,
    has_size: bool,
    has_shape: bool,
    colours: &'static [&'static str],
) -> Category {
    Category {
        name,
        half,
        z,
        has_size,
        has_shape,
        colours,
    }
}

pub(super) const CATEGORIES: &[Category] = &[
    cat(
        "bed",
        [1.0, 0.35],
        0.4,
        true,
        false,
        &["white", "blue", "grey", "brown", "red"],
    ),
    cat(
        "nightstand",
        [0.3, 0.3],
        0.3,
        false,
        false,
        &["brown", "white", "black"],
    ),
    cat(
        "wardrobe",
        [0.6, 1.0],
        1.0,
        true,
        false,
        &["brown", "white", "black"],
    ),
    cat(
        "lamp",
        [0.2, 0.4],
        0.9,
        true,
        false,
        &["white", "yellow", "black", "red"],
    ),
    cat(
        "painting",
        [0.5, 0.35],
        1.6,
        true,
        false,
        &["red", "blue", "green", "yellow", "orange"],
    ),
    cat(
        "desk",
        [0.7, 0.4],
        0.4,
        true,
        false,
        &["brown", "white", "black"],
    ),
    cat(
        "sofa",
        [1.0, 0.4],
        0.45,
        true,
        false,
        &["blue", "grey", "brown", "green", "red"],
    ),
    cat(
        "armchair",
        [0.5, 0.45],
        0.45,
        false,
        false,
        &["red", "brown", "green", "blue"],
    ),
    cat("tv", [0.6, 0.35], 1.1, true, false, &["black", "grey"]),
    cat(
        "coffee table",
        [0.6, 0.25],
        0.25,
        false,
        true,
        &["brown", "white", "black"],
    ),
    cat(
        "rug",
        [0.9, 0.05],
        0.05,
        true,
        true,
        &["red", "blue", "green", "grey"],
    ),
    cat("plant", [0.25, 0.5], 0.5, true, false, &["green"]),
    cat(
        "fridge",
        [0.45, 0.9],
        0.9,
        false,
        false,
        &["white", "grey", "black"],
    ),
    cat(
        "stove",
        [0.4, 0.45],
        0.45,
        false,
        false,
        &["white", "black", "grey"],
    ),
    cat("sink", [0.35, 0.15], 0.85, false, false, &["white", "grey"]),
    cat(
        "cabinet",
        [0.5, 0.45],
        0.45,
        true,
        false,
        &["brown", "white", "grey"],
    ),
    cat(
        "microwave",
        [0.25, 0.15],
        1.05,
        false,
        false,
        &["white", "black"],
    ),
    cat(
        "dining table",
        [0.9, 0.38],
        0.38,
        true,
        true,
        &["brown", "white", "black"],
    ),
    cat(
        "chair",
        [0.25, 0.45],
        0.45,
        false,
        false,
        &["brown", "black", "white", "red"],
    ),
    cat(
        "vase",
        [0.12, 0.2],
        1.0,
        true,
        true,
        &["blue", "white", "red", "yellow"],
    ),
    cat(
        "mirror",
        [0.35, 0.45],
        1.5,
        true,
        true,
        &["white", "black", "brown"],
    ),
    cat("toilet", [0.2, 0.4], 0.4, false, false, &["white"]),
    cat("bathtub", [0.8, 0.3], 0.3, false, false, &["white", "blue"]),
    cat(
        "towel",
        [0.3, 0.3],
        1.0,
        false,
        false,
        &["white", "blue", "pink", "yellow", "green"],
    ),
    cat("shower", [0.45, 1.0], 1.0, false, false, &["white", "grey"]),
    cat(
        "washing machine",
        [0.3, 0.45],
        0.45,
        false,
        false,
        &["white", "grey"],
    ),
    cat("dryer", [0.3, 0.45], 0.45, false, false, &["white", "grey"]),
    cat(
        "basket",
        [0.25, 0.25],
        0.25,
        true,
        true,
        &["brown", "white", "blue"],
    ),
    cat(
        "shelf",
        [0.5, 0.6],
        1.0,
        true,
        false,
        &["brown", "white", "black"],
    ),
    cat(
        "bookshelf",
        [0.6, 1.0],
        1.0,
        true,
        false,
        &["brown", "black", "white"],
    ),
    cat(
        "computer",
        [0.25, 0.2],
        0.9,
        false,
        false,
        &["black", "grey", "white"],
    ),
    cat(
        "treadmill",
        [0.4, 0.6],
        0.6,
        false,
        false,
        &["black", "grey"],
    ),
    cat("bench", [0.6, 0.25], 0.25, true, false, &["brown", "black"]),
    cat(
        "mat",
        [0.5, 0.05],
        0.05,
        false,
        false,
        &["blue", "purple", "pink", "green"],
    ),
    cat("globe", [0.2, 0.2], 1.0, false, false, &["blue"]),
    cat("box", [0.25, 0.25], 0.25, true, false, &["brown"]),
    cat("clock", [0.2, 0.2], 2.0, false, true, &["white", "black"]),
];

pub(super) fn category(name: &str) -> &'static Category {
    CATEGORIES
        .iter()
        .find(|c| c.name == name)
        .unwrap_or(&CATEGORIES[0])
}

pub(super) struct RoomType {
    pub(super) kind: &'static str,
    pub(super) wall: [u8; 3],
    pub(super) floor: [u8; 3],
    /// Typical objects, most typical first, with weights.
    pub(super) objects: &'static [(&'static str, f64)],
}

pub(super) const ROOM_TYPES: &[RoomType] = &[
    RoomType {
        kind: "bedroom",
        wall: [205, 190, 165],
        floor: [150, 110, 70],
        objects: &[
            ("bed", 3.0),
            ("nightstand", 2.0),
            ("wardrobe", 2.0),
            ("lamp", 1.5),
            ("painting", 1.0),
            ("desk", 1.0),
            ("rug", 1.0),
            ("mirror", 0.5),
            ("plant", 0.5),
            ("clock", 0.5),
        ],
    },
    RoomType {
        kind: "bathroom",
        wall: [200, 225, 235],
        floor: [210, 210, 215],
        objects: &[
            ("mirror", 3.0),
            ("sink", 3.0),
            ("toilet", 3.0),
            ("bathtub", 2.0),
            ("towel", 2.0),
            ("shower", 1.5),
            ("cabinet", 1.0),
            ("plant", 0.3),
        ],
    },
    RoomType {
        kind: "kitchen",
        wall: [235, 225, 190],
        floor: [170, 170, 160],
        objects: &[
            ("fridge", 3.0),
            ("stove", 3.0),
            ("sink", 2.0),
            ("cabinet", 2.0),
            ("microwave", 2.0),
            ("clock", 1.0),
            ("chair", 1.0),
            ("plant", 0.5),
        ],
    },
    RoomType {
        kind: "living room",
        wall: [225, 205, 175],
        floor: [120, 85, 55],
        objects: &[
            ("sofa", 3.0),
            ("armchair", 2.0),
            ("tv", 2.0),
            ("coffee table", 2.0),
            ("rug", 1.5),
            ("lamp", 1.5),
            ("painting", 1.5),
            ("plant", 1.5),
            ("bookshelf", 0.5),
        ],
    },
    RoomType {
        kind: "dining room",
        wall: [215, 195, 195],
        floor: [140, 95, 60],
        objects: &[
            ("dining table", 3.0),
            ("chair", 3.0),
            ("cabinet", 1.5),
            ("vase", 1.5),
            ("painting", 1.5),
            ("plant", 1.0),
            ("clock", 0.5),
            ("lamp", 0.5),
        ],
    },
    RoomType {
        kind: "office",
        wall: [200, 205, 200],
        floor: [110, 110, 120],
        objects: &[
            ("desk", 3.0),
            ("chair", 2.5),
            ("computer", 2.5),
            ("bookshelf", 2.0),
            ("lamp", 1.5),
            ("plant", 1.0),
            ("painting", 0.5),
            ("clock", 0.5),
        ],
    },
    RoomType {
        kind: "laundry room",
        wall: [225, 230, 225],
        floor: [185, 185, 175],
        objects: &[
            ("washing machine", 3.0),
            ("dryer", 3.0),
            ("basket", 2.0),
            ("shelf", 2.0),
            ("sink", 1.0),
            ("towel", 1.0),
        ],
    },
    RoomType {
        kind: "gym",
        wall: [190, 200, 215],
        floor: [70, 70, 75],
        objects: &[
            ("treadmill", 3.0),
            ("bench", 2.0),
            ("mat", 2.0),
            ("mirror", 1.5),
            ("towel", 1.0),
            ("tv", 0.5),
        ],
    },
    RoomType {
        kind: "library",
        wall: [170, 140, 110],
        floor: [100, 65, 40],
        objects: &[
            ("bookshelf", 3.0),
            ("armchair", 2.0),
            ("globe", 1.5),
            ("lamp", 1.5),
            ("desk", 1.0),
            ("rug", 1.0),
            ("painting", 0.5),
        ],
    },
    RoomType {
        kind: "closet",
        wall: [220, 215, 205],
        floor: [160, 130, 100],
        objects: &[
            ("shelf", 3.0),
            ("wardrobe", 2.0),
            ("basket", 2.0),
            ("box", 2.0),
            ("mirror", 1.0),
        ],
    },
];

pub(super) const HALLWAY: RoomType = RoomType {
    kind: "hallway",
    wall: [230, 230, 220],
    floor: [135, 100, 70],
    objects: &[
        ("painting", 2.0),
        ("plant", 2.0),
        ("lamp", 1.0),
        ("bench", 1.0),
        ("clock", 1.0),
        ("rug", 1.0),
    ],
};
pub(super) const STAIRS_WALL: [u8; 3] = [210, 205, 195];
pub(super) const STAIRS_FLOOR: [u8; 3] = [110, 80, 55];

pub(super) fn room_type(kind: &str) -> &'static RoomType {
    ROOM_TYPES
        .iter()
        .find(|r| r.kind == kind)
        .unwrap_or(&HALLWAY)
}

/// Weights for picking extra room types beyond the four every house has.
pub(super) const EXTRA_ROOM_WEIGHTS: &[(&str, f64)] = &[
    ("bedroom", 3.0),
    ("bathroom", 2.0),
    ("office", 1.0),
    ("dining room", 1.0),
    ("laundry room", 1.0),
    ("closet", 1.0),
    ("gym", 0.5),
    ("library", 0.5),
    ("living room", 0.4),
    ("kitchen", 0.2),
];
