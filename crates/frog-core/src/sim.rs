//! Scene simulator: seeded, deterministic 2D LiDAR scans of rooms,
//! corridors and open areas with furniture and walking people, annotated
//! as FROG annotates (one circle per person, SPEC section 2).
//!
//! A [`SimConfig`] fixes the sensor ([`ScanGeometry`]) and the ranges every
//! scene parameter is drawn from (domain randomisation); [`simulate`] draws
//! `scans` scans in sequences of `scene_length` (one world and its people,
//! moving at the sensor's rate), renders them with [`crate::raycast`] and a
//! sensor model (range noise constant plus proportional, mixed pixels at
//! depth edges, dropouts as `+inf`, NaN beams, returns beyond `far` kept as
//! measured) and annotates every person whose centre lies in `[near, far)`
//! and in the field of view and whose legs end at least
//! [`SimConfig::min_beams`] beams.
//!
//! Pure computation: same seed and config, same bits, whatever the number
//! of threads (a platform's libm `sin`/`atan2` may differ in the last bit).

use crate::geometry::{wrap_angle, ScanGeometry};
use crate::raycast::{cast_scan, Shape, Vec2};
use std::f64::consts::{PI, TAU};

/// SplitMix64: tiny and reproducible everywhere.
#[derive(Debug, Clone)]
pub struct SimRng(u64);

impl SimRng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[0, 1)`.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, (lo, hi): (f64, f64)) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    /// Standard normal (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        (-2.0 * u.ln()).sqrt() * (TAU * self.uniform()).cos()
    }
    /// `true` with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }
    /// An integer in `lo..=hi`.
    pub fn int(&mut self, lo: usize, hi: usize) -> usize {
        let (lo, hi) = (lo.min(hi), lo.max(hi));
        lo + (self.next_u64() % ((hi - lo) as u64).saturating_add(1)) as usize
    }
}

/// The ranges scenes are drawn from. Every `(lo, hi)` pair is uniform.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    pub geometry: ScanGeometry,
    /// Seconds between scans (the sensor's rate).
    pub scan_period: f64,
    /// People per scene.
    pub people: (usize, usize),
    /// Share of people placed inside the room (the rest anywhere around
    /// the sensor, up to 1.2 x far, walls or not).
    pub in_room: f64,
    /// Leg radius (m), stance width between leg centres (m), walking speed
    /// (m/s), gait frequency (steps/s) and swing amplitude (m).
    pub leg_radius: (f64, f64),
    pub stance: (f64, f64),
    /// Share of people (of those not drawn as blobs, `blob_people`)
    /// whose legs are side by side, touching: their
    /// stance (across the heading) is two leg radii, from 2 cm less (the
    /// outlines merge) to 1 cm more, instead of drawn from `stance` with
    /// at least a 2 cm gap. Standing, the legs touch (feet together);
    /// walking, the swing parts them and they touch as they pass. 0 in
    /// [`SimConfig::new`], which keeps the scenes of the releases before
    /// it (no person's legs touch).
    pub touching_legs: f64,
    /// Share of people seen as one wide blob at knee height (a coat, a
    /// dress, legs in a wide skirt): a single circle of radius
    /// [`BLOB_RADIUS`] at the person's centre, no gait. 0 in
    /// [`SimConfig::new`] (no extra draws: the scenes of the releases
    /// before it).
    pub blob_people: f64,
    pub speed: (f64, f64),
    pub gait_frequency: (f64, f64),
    pub swing: (f64, f64),
    /// Share of people standing still.
    pub standing: f64,
    /// Share of people who walk with 1-3 companions (a group).
    pub groups: f64,
    /// Room or corridor extent around the sensor (m).
    pub room_size: (f64, f64),
    /// Furniture pieces (4 thin legs each), pillars, plants, benches (a
    /// seat edge on two legs) and fences (a row of posts) per scene.
    pub furniture: (usize, usize),
    pub pillars: (usize, usize),
    pub plants: (usize, usize),
    pub benches: (usize, usize),
    pub fences: (usize, usize),
    /// Share of wall segments that return nothing (glass, black surfaces).
    pub absorbing_walls: f64,
    /// Range noise: standard deviation `constant + proportional * range` (m).
    pub noise_constant: (f64, f64),
    pub noise_proportional: (f64, f64),
    /// Probabilities per beam: no return (`+inf`), invalid (`NaN`), and a
    /// mixed pixel (a range between both sides) at a depth edge.
    pub dropout: (f64, f64),
    pub nan_beams: (f64, f64),
    pub mixed_pixel: (f64, f64),
    /// Fewest beams that must end on a person's legs for an annotation.
    pub min_beams: usize,
    /// Scans per scene (one world, people moving through it).
    pub scene_length: usize,
    /// Share of scenes labelled validation (`split = 1`).
    pub validation_fraction: f64,
    /// Share of scenes in which the sensor drives (a robot) rather than
    /// stands; its speed (m/s) and turn rate (rad/s) when it does.
    pub moving_sensor: f64,
    pub sensor_speed: (f64, f64),
    pub sensor_turn_rate: (f64, f64),
}

impl SimConfig {
    /// Wide randomisation around FROG-like indoor scenes, for `geometry`.
    pub fn new(geometry: ScanGeometry) -> Self {
        Self {
            geometry,
            scan_period: 1.0 / 15.0,
            people: (0, 10),
            in_room: 0.85,
            leg_radius: (0.04, 0.09),
            stance: (0.15, 0.35),
            touching_legs: 0.0,
            blob_people: 0.0,
            speed: (0.3, 1.8),
            gait_frequency: (0.7, 1.2),
            swing: (0.05, 0.3),
            standing: 0.25,
            groups: 0.25,
            // Up to twice the sensor's reach, so people are seen out to `far`.
            room_size: (4.0, 25f64.max(2.0 * geometry.far())),
            furniture: (0, 6),
            pillars: (0, 4),
            plants: (0, 3),
            benches: (0, 2),
            fences: (0, 2),
            absorbing_walls: 0.1,
            noise_constant: (0.0, 0.02),
            noise_proportional: (0.0, 0.01),
            dropout: (0.0, 0.03),
            nan_beams: (0.0, 0.01),
            mixed_pixel: (0.0, 0.5),
            min_beams: 3,
            scene_length: 50,
            validation_fraction: 0.2,
            moving_sensor: 0.5,
            sensor_speed: (0.2, 1.2),
            sensor_turn_rate: (-0.4, 0.4),
        }
    }
}

/// One simulated person: centre, heading and gait state.
#[derive(Debug, Clone)]
struct Person {
    centre: Vec2,
    heading: f64,
    speed: f64,
    leg_radius: f64,
    stance: f64,
    swing: f64,
    frequency: f64,
    phase: f64,
}

impl Person {
    /// Both leg centres at time `t` (s): side by side across the heading,
    /// swinging in opposition along it.
    fn legs(&self, t: f64) -> [Vec2; 2] {
        let (s, c) = self.heading.sin_cos();
        let swing = if self.speed > 0.0 {
            self.swing * (TAU * self.frequency * t + self.phase).sin()
        } else {
            0.0
        };
        let side = (-s * self.stance / 2.0, c * self.stance / 2.0);
        let fore = (c * swing, s * swing);
        let at = |k: f64| {
            Vec2::new(
                self.centre.x + k * (side.0 + fore.0),
                self.centre.y + k * (side.1 + fore.1),
            )
        };
        [at(1.0), at(-1.0)]
    }

    /// The stance as `config` draws it: one blob for a `blob_people`
    /// share of people, legs touching for a `touching_legs` share of the
    /// rest, otherwise at least two legs and 2 cm wide (never
    /// overlapping). Nothing is drawn from `rng` for a share of 0, so such
    /// configs keep their scenes bit for bit.
    fn posture(mut self, config: &SimConfig, rng: &mut SimRng) -> Self {
        if config.blob_people > 0.0 && rng.chance(config.blob_people) {
            // Both "legs" are one circle at the centre: the caster and
            // the annotation (centre, radius, beams on it) need nothing else.
            self.leg_radius = rng.range(BLOB_RADIUS);
            self.stance = 0.0;
            self.swing = 0.0;
        } else if config.touching_legs > 0.0 && rng.chance(config.touching_legs) {
            self.stance = 2.0 * self.leg_radius + rng.range((-0.02, 0.01));
        } else {
            self.stance = self.stance.max(2.0 * self.leg_radius + 0.02);
        }
        self
    }

    /// Farthest any point of a leg gets from the centre: legs sit
    /// `stance / 2` to the side and swing up to `swing` along the heading.
    fn extent(&self) -> f64 {
        (self.stance / 2.0).hypot(self.swing) + self.leg_radius
    }

    /// Where the centre is at `t` (people walk straight at constant speed).
    fn centre_at(&self, t: f64) -> Vec2 {
        let (s, c) = self.heading.sin_cos();
        Vec2::new(
            self.centre.x + c * self.speed * t,
            self.centre.y + s * self.speed * t,
        )
    }

    fn position(&self, t: f64) -> Person {
        let mut p = self.clone();
        let (s, c) = self.heading.sin_cos();
        p.centre = Vec2::new(
            self.centre.x + c * self.speed * t,
            self.centre.y + s * self.speed * t,
        );
        p
    }
}

/// Where the sensor is in the world frame at one scan.
struct SensorPose {
    x: f64,
    y: f64,
    yaw: f64,
}

impl SensorPose {
    /// After `t` seconds of driving forward at `speed` (m/s) along its own
    /// heading, turning at `turn` rad/s, from the origin facing `heading`.
    fn driving(speed: f64, heading: f64, turn: f64, t: f64) -> Self {
        // The arc in the start frame (a line when not turning), then
        // rotated by the start heading.
        let (fx, fy) = if turn.abs() < 1e-9 {
            (speed * t, 0.0)
        } else {
            (
                speed / turn * (turn * t).sin(),
                speed / turn * (1.0 - (turn * t).cos()),
            )
        };
        let (hs, hc) = heading.sin_cos();
        SensorPose {
            x: hc * fx - hs * fy,
            y: hs * fx + hc * fy,
            yaw: heading + turn * t,
        }
    }

    /// A world point in the sensor's frame.
    fn point(&self, p: Vec2) -> Vec2 {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (p.x - self.x, p.y - self.y);
        Vec2::new(c * dx + s * dy, -s * dx + c * dy)
    }

    fn shape(&self, shape: &Shape) -> Shape {
        match *shape {
            Shape::Segment { a, b } => Shape::Segment {
                a: self.point(a),
                b: self.point(b),
            },
            Shape::Circle { centre, radius } => Shape::Circle {
                centre: self.point(centre),
                radius,
            },
        }
    }
}

/// Distance from `p` to the segment `a`-`b`.
fn point_segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    let (abx, aby) = (b.x - a.x, b.y - a.y);
    let len2 = abx * abx + aby * aby;
    let t = if len2 > 0.0 {
        (((p.x - a.x) * abx + (p.y - a.y) * aby) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p.x - (a.x + t * abx)).hypot(p.y - (a.y + t * aby))
}

/// Distance between the segments `a`-`b` and `c`-`d` (0 when they cross).
fn segment_distance(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> f64 {
    let cross = |o: Vec2, p: Vec2, q: Vec2| (p.x - o.x) * (q.y - o.y) - (p.y - o.y) * (q.x - o.x);
    let (d1, d2) = (cross(c, d, a), cross(c, d, b));
    let (d3, d4) = (cross(a, b, c), cross(a, b, d));
    if d1 * d2 < 0.0 && d3 * d4 < 0.0 {
        return 0.0;
    }
    point_segment_distance(a, c, d)
        .min(point_segment_distance(b, c, d))
        .min(point_segment_distance(c, a, b))
        .min(point_segment_distance(d, a, b))
}

/// Closest approach of a point moving along `a`-`b` to a shape's surface
/// (negative inside a circle).
fn path_clearance(a: Vec2, b: Vec2, shape: &Shape) -> f64 {
    match *shape {
        Shape::Segment { a: c, b: d } => segment_distance(a, b, c, d),
        Shape::Circle { centre, radius } => point_segment_distance(centre, a, b) - radius,
    }
}

/// Radius range (m) of [`SimConfig::blob_people`]'s blobs.
pub const BLOB_RADIUS: (f64, f64) = (0.12, 0.25);

/// Clearance kept between a driving sensor (a robot's body) and the world.
pub const ROBOT_RADIUS: f64 = 0.35;
/// Clearance kept between people's leg circles and anything else.
const PERSON_MARGIN: f64 = 0.05;

/// The static part of a scene: shapes and which of them return nothing.
struct World {
    shapes: Vec<Shape>,
    absorbing: Vec<bool>,
    /// The room's rectangle `(x0, y0, width, height)`.
    room: (f64, f64, f64, f64),
}

fn world(config: &SimConfig, rng: &mut SimRng) -> World {
    let mut shapes = Vec::new();
    let mut absorbing = Vec::new();
    // Nothing within reach of the robot the sensor sits on (a plant's
    // leaves or a fence post can spread from a centre drawn farther out).
    let origin = Vec2::new(0.0, 0.0);
    let mut push = |s: Shape, a: bool, shapes: &mut Vec<Shape>| {
        if path_clearance(origin, origin, &s) >= ROBOT_RADIUS + PERSON_MARGIN {
            shapes.push(s);
            absorbing.push(a);
        }
    };
    // Walls: a room or a corridor (long, narrow) around the sensor, each
    // side split into pieces with doorway gaps; sometimes an open area.
    let size = rng.range(config.room_size);
    let corridor = rng.chance(0.3);
    let (w, h) = if corridor {
        (size, rng.range((2.0, 4.0)))
    } else {
        (size, rng.range((0.5 * size, size)))
    };
    let (x0, y0) = (-rng.range((0.2, 0.5)) * w, -rng.range((0.3, 0.7)) * h);
    let corners = [(x0, y0), (x0 + w, y0), (x0 + w, y0 + h), (x0, y0 + h)];
    let open = rng.chance(0.15);
    for side in 0..4 {
        if open && side != 0 {
            continue; // an open area: one wall in view, or none
        }
        let (a, b) = (corners[side], corners[(side + 1) % 4]);
        let pieces = rng.int(1, 4);
        for k in 0..pieces {
            let t0 = k as f64 / pieces as f64;
            let gap = if rng.chance(0.4) {
                // A doorway of 0.8-1.6 m on this side (at most half a piece).
                (rng.range((0.8, 1.6)) / (b.0 - a.0).hypot(b.1 - a.1)).min(0.5 / pieces as f64)
            } else {
                0.0
            };
            let t1 = ((k + 1) as f64 / pieces as f64 - gap).max(t0);
            let p = |t: f64| Vec2::new(a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
            push(
                Shape::Segment { a: p(t0), b: p(t1) },
                rng.chance(config.absorbing_walls),
                &mut shapes,
            );
        }
    }
    // Somewhere in the room, but not on top of the sensor (a pillar around
    // it would blind every beam).
    let inside = |rng: &mut SimRng| {
        for _ in 0..64 {
            let p = Vec2::new(x0 + rng.uniform() * w, y0 + rng.uniform() * h);
            if p.x.hypot(p.y) > 1.0 {
                return p;
            }
        }
        // A room too small to hold anything away from the sensor: a corner.
        Vec2::new(x0 + w, y0 + h)
    };
    // Tables and chairs: four thin legs (the classic false positives).
    for _ in 0..rng.int(config.furniture.0, config.furniture.1) {
        let c = inside(rng);
        let (fw, fd, r) = (
            rng.range((0.35, 1.4)),
            rng.range((0.35, 0.9)),
            rng.range((0.01, 0.04)),
        );
        let turn = rng.range((0.0, PI));
        let (s, co) = turn.sin_cos();
        for (dx, dy) in [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)] {
            let (px, py) = (dx * fw, dy * fd);
            let centre = Vec2::new(c.x + co * px - s * py, c.y + s * px + co * py);
            push(Shape::Circle { centre, radius: r }, false, &mut shapes);
        }
    }
    for _ in 0..rng.int(config.pillars.0, config.pillars.1) {
        push(
            Shape::Circle {
                centre: inside(rng),
                radius: rng.range((0.1, 0.4)),
            },
            false,
            &mut shapes,
        );
    }
    // Plants and bushes: clusters of small circles.
    for _ in 0..rng.int(config.plants.0, config.plants.1) {
        let c = inside(rng);
        for _ in 0..rng.int(4, 12) {
            let (d, a) = (rng.range((0.0, 0.35)), rng.range((0.0, TAU)));
            let centre = Vec2::new(c.x + d * a.cos(), c.y + d * a.sin());
            push(
                Shape::Circle {
                    centre,
                    radius: rng.range((0.01, 0.06)),
                },
                false,
                &mut shapes,
            );
        }
    }
    // Benches: a seat edge (a segment) over two thick legs.
    for _ in 0..rng.int(config.benches.0, config.benches.1) {
        let (c, turn, len) = (inside(rng), rng.range((0.0, PI)), rng.range((1.0, 2.5)));
        let (dx, dy) = (turn.cos() * len / 2.0, turn.sin() * len / 2.0);
        let (a, b) = (Vec2::new(c.x - dx, c.y - dy), Vec2::new(c.x + dx, c.y + dy));
        push(Shape::Segment { a, b }, false, &mut shapes);
        for end in [a, b] {
            push(
                Shape::Circle {
                    centre: end,
                    radius: rng.range((0.03, 0.06)),
                },
                false,
                &mut shapes,
            );
        }
    }
    // Fences: a row of thin posts, regularly spaced.
    for _ in 0..rng.int(config.fences.0, config.fences.1) {
        let (c, turn) = (inside(rng), rng.range((0.0, PI)));
        let (posts, gap, r) = (
            rng.int(4, 16),
            rng.range((0.1, 0.4)),
            rng.range((0.01, 0.03)),
        );
        for k in 0..posts {
            let t = (k as f64 - posts as f64 / 2.0) * gap;
            let centre = Vec2::new(c.x + turn.cos() * t, c.y + turn.sin() * t);
            push(Shape::Circle { centre, radius: r }, false, &mut shapes);
        }
    }
    World {
        shapes,
        absorbing,
        room: (x0, y0, w, h),
    }
}

/// Where a driving sensor is at `samples` evenly spaced times over
/// `duration` (two samples at the origin for a standing one).
fn sensor_track(motion: (f64, f64, f64), duration: f64, samples: usize) -> Vec<Vec2> {
    let (speed, heading, turn) = motion;
    (0..samples)
        .map(|k| {
            let t = duration * k as f64 / (samples - 1) as f64;
            let pose = SensorPose::driving(speed, heading, turn, t);
            Vec2::new(pose.x, pose.y)
        })
        .collect()
}

/// Samples of a sensor track: at most 5 cm of driving apart (less than
/// the robot's clearance, so no wall slips between two of them).
fn track_samples(speed: f64, duration: f64) -> usize {
    ((speed * duration / 0.05).ceil() as usize).clamp(2, 4096)
}

/// How the sensor moves in one scene, `(speed, heading, turn)`: a driving
/// robot whose whole track keeps [`ROBOT_RADIUS`] from every wall and
/// object (up to 8 draws), else a standing one facing a random direction.
fn sensor_motion(
    config: &SimConfig,
    world: &World,
    duration: f64,
    rng: &mut SimRng,
) -> (f64, f64, f64) {
    // Every sensor faces a random direction (walls are not always parallel
    // to the beams' axes, corridors not always seen lengthwise).
    let facing = rng.range((-PI, PI));
    if !rng.chance(config.moving_sensor) {
        return (0.0, facing, 0.0);
    }
    for _ in 0..8 {
        let motion = (
            rng.range(config.sensor_speed),
            rng.range((-PI, PI)),
            rng.range(config.sensor_turn_rate),
        );
        let track = sensor_track(motion, duration, track_samples(motion.0, duration));
        let clear = track.windows(2).all(|w| {
            world
                .shapes
                .iter()
                .all(|shape| path_clearance(w[0], w[1], shape) >= ROBOT_RADIUS)
        });
        if clear {
            return motion;
        }
    }
    (0.0, facing, 0.0)
}

/// Whether `p` walks its whole path (over `duration`) in free space: its
/// legs never touch a wall or object, another person already placed, or
/// the robot carrying the sensor (`track`, evenly spaced in time).
fn walks_free(p: &Person, placed: &[Person], world: &World, track: &[Vec2], duration: f64) -> bool {
    let (a, b) = (p.centre_at(0.0), p.centre_at(duration));
    let reach = p.extent() + PERSON_MARGIN;
    if world
        .shapes
        .iter()
        .any(|shape| path_clearance(a, b, shape) < reach)
    {
        return false;
    }
    let origin = Vec2::new(0.0, 0.0);
    let relative = |q: &Person, t: f64| {
        let (u, v) = (p.centre_at(t), q.centre_at(t));
        Vec2::new(u.x - v.x, u.y - v.y)
    };
    // Both walk straight at constant velocity: their offset moves along a
    // segment, so the closest approach is exact.
    if placed.iter().any(|q| {
        point_segment_distance(origin, relative(q, 0.0), relative(q, duration)) < reach + q.extent()
    }) {
        return false;
    }
    let n = track.len();
    (0..n - 1).all(|k| {
        let at = |k: usize| {
            let c = p.centre_at(duration * k as f64 / (n - 1) as f64);
            Vec2::new(c.x - track[k].x, c.y - track[k].y)
        };
        point_segment_distance(origin, at(k), at(k + 1)) >= p.extent() + ROBOT_RADIUS
    })
}

fn people(
    config: &SimConfig,
    world: &World,
    track: &[Vec2],
    duration: f64,
    rng: &mut SimRng,
) -> Vec<Person> {
    let far = config.geometry.far();
    let total = rng.int(config.people.0, config.people.1);
    let mut out: Vec<Person> = Vec::with_capacity(total);
    // Crowded rooms may not fit everyone: give up after a fixed number of
    // draws (fewer people, never an endless loop).
    let mut attempts = 0;
    while out.len() < total && attempts < 40 * total.max(1) {
        attempts += 1;
        // Mostly in the room (where the sensor can see them), the rest
        // anywhere around, inside and beyond [near, far) and behind walls.
        let centre = if rng.chance(config.in_room) {
            let (x0, y0, w, h) = world.room;
            Vec2::new(x0 + rng.uniform() * w, y0 + rng.uniform() * h)
        } else {
            let (d, a) = (rng.range((0.6, far * 1.2)), rng.range((-PI, PI)));
            Vec2::new(d * a.cos(), d * a.sin())
        };
        let standing = rng.chance(config.standing);
        let leader = Person {
            centre,
            heading: rng.range((-PI, PI)),
            speed: if standing {
                0.0
            } else {
                rng.range(config.speed)
            },
            leg_radius: rng.range(config.leg_radius),
            stance: rng.range(config.stance),
            swing: rng.range(config.swing),
            frequency: rng.range(config.gait_frequency),
            phase: rng.range((0.0, TAU)),
        }
        .posture(config, rng);
        // Sometimes a group: companions side by side or behind, at the
        // leader's speed and heading, with their own legs and gait.
        let group = if rng.chance(config.groups) {
            rng.int(1, 3)
        } else {
            0
        };
        if !walks_free(&leader, &out, world, track, duration) {
            continue;
        }
        out.push(leader.clone());
        let (s, c) = leader.heading.sin_cos();
        for k in 0..group {
            if out.len() >= total {
                break;
            }
            let (side, back) = (
                rng.range((0.5, 0.9)) * if k % 2 == 0 { 1.0 } else { -1.0 },
                rng.range((-0.6, 0.6)),
            );
            let companion = Person {
                centre: Vec2::new(
                    leader.centre.x - s * side * (1 + k / 2) as f64 - c * back,
                    leader.centre.y + c * side * (1 + k / 2) as f64 - s * back,
                ),
                leg_radius: rng.range(config.leg_radius),
                stance: rng.range(config.stance),
                swing: rng.range(config.swing),
                frequency: rng.range(config.gait_frequency),
                phase: rng.range((0.0, TAU)),
                ..leader.clone()
            }
            .posture(config, rng);
            // A companion who would overlap someone or something stays home.
            if walks_free(&companion, &out, world, track, duration) {
                out.push(companion);
            }
        }
    }
    out
}

/// A FROG-format simulated set: the arrays of SPEC section 2.
#[derive(Debug, Clone, PartialEq)]
pub struct SimData {
    /// `(N, W)` ranges, row-major.
    pub scans: Vec<f32>,
    pub num_beams: usize,
    pub timestamps: Vec<f64>,
    /// `(M, 6)` rows: x, y, radius, distance, angle, half-angle.
    pub circles: Vec<[f32; 6]>,
    pub circle_idx: Vec<u32>,
    pub circle_num: Vec<u32>,
    pub split: Vec<u8>,
    /// What each `circles` row was made from (same order): both leg
    /// centres and the leg radius, `[x0, y0, x1, y1, r]` in the sensor's
    /// frame. Not part of the file format: for tests and training tools
    /// that want more than FROG annotates.
    pub legs: Vec<[f32; 5]>,
}

/// One scene's scans: the arrays of SPEC section 2 for `len` scans
/// (timestamps relative to the scene's start).
fn scene(config: &SimConfig, len: usize, rng: &mut SimRng) -> SimData {
    let g = &config.geometry;
    let mut data = SimData {
        scans: Vec::with_capacity(len * g.num_beams()),
        num_beams: g.num_beams(),
        timestamps: Vec::with_capacity(len),
        circles: Vec::new(),
        circle_idx: Vec::with_capacity(len),
        circle_num: Vec::with_capacity(len),
        split: Vec::with_capacity(len),
        legs: Vec::new(),
    };
    let world = world(config, rng);
    // A driving sensor, as a robot drives: forward along its own heading at
    // `speed`, turning at `turn` rad/s (an arc; a line when `turn` is 0),
    // starting at the origin facing `heading`, clear of walls and objects.
    let duration = len as f64 * config.scan_period;
    let (speed, heading, turn) = sensor_motion(config, &world, duration, rng);
    let track = sensor_track(
        (speed, heading, turn),
        duration,
        track_samples(speed, duration),
    );
    let crowd = people(config, &world, &track, duration, rng);
    let split = u8::from(rng.chance(config.validation_fraction));
    let noise = (
        rng.range(config.noise_constant),
        rng.range(config.noise_proportional),
    );
    let (dropout, nan, mixed) = (
        rng.range(config.dropout),
        rng.range(config.nan_beams),
        rng.range(config.mixed_pixel),
    );
    for step in 0..len {
        let t = step as f64 * config.scan_period;
        let pose = SensorPose::driving(speed, heading, turn, t);
        let now: Vec<Person> = crowd.iter().map(|p| p.position(t)).collect();
        let mut shapes: Vec<Shape> = world.shapes.iter().map(|s| pose.shape(s)).collect();
        let first_leg = shapes.len();
        let now_legs: Vec<[Vec2; 2]> = now
            .iter()
            .map(|p| p.legs(t).map(|l| pose.point(l)))
            .collect();
        for (p, legs) in now.iter().zip(&now_legs) {
            for &leg in legs {
                shapes.push(Shape::Circle {
                    centre: leg,
                    radius: p.leg_radius,
                });
            }
        }
        let hits = cast_scan(g, &shapes);
        // Ranges as a sensor measures them.
        let truth: Vec<f64> = hits
            .iter()
            .map(|h| match h {
                Some(h) if h.shape < first_leg && world.absorbing[h.shape] => f64::INFINITY,
                Some(h) => h.range,
                None => f64::INFINITY,
            })
            .collect();
        // Beams whose range is a mixed pixel do not end on what they hit.
        let mut mixed_beam = vec![false; truth.len()];
        for (i, &r) in truth.iter().enumerate() {
            let value = if rng.chance(nan) {
                f64::NAN
            } else if rng.chance(dropout) || !r.is_finite() {
                f64::INFINITY
            } else {
                let edge = [i.wrapping_sub(1), i + 1]
                    .into_iter()
                    .filter_map(|j| truth.get(j))
                    .find(|&&n| n.is_finite() && (n - r).abs() > 0.3);
                let base = match edge {
                    Some(&n) if rng.chance(mixed) => {
                        mixed_beam[i] = true;
                        r + rng.uniform() * (n - r)
                    }
                    _ => r,
                };
                (base + rng.normal() * (noise.0 + noise.1 * base)).max(0.0)
            };
            data.scans.push(value as f32);
        }
        // Annotations, in the order people were drawn.
        data.circle_idx.push(data.circles.len() as u32);
        let mut count = 0;
        for (k, p) in now.iter().enumerate() {
            let legs = now_legs[k];
            let centre = Vec2::new((legs[0].x + legs[1].x) / 2.0, (legs[0].y + legs[1].y) / 2.0);
            let half_gap = ((legs[0].x - legs[1].x).hypot(legs[0].y - legs[1].y)) / 2.0;
            let radius = half_gap + p.leg_radius;
            let dist = centre.x.hypot(centre.y);
            let angle = centre.y.atan2(centre.x);
            let rel = wrap_angle(angle - g.angle_min()).rem_euclid(TAU);
            let in_view = rel < g.fov();
            let own = [first_leg + 2 * k, first_leg + 2 * k + 1];
            let measured = &data.scans[data.scans.len() - g.num_beams()..];
            let beams = (0..hits.len())
                .filter(|&i| {
                    measured[i].is_finite()
                        && !mixed_beam[i]
                        && hits[i].is_some_and(|h| own.contains(&h.shape))
                })
                .count();
            if dist >= g.near() && dist < g.far() && in_view && beams >= config.min_beams {
                data.circles.push([
                    centre.x as f32,
                    centre.y as f32,
                    radius as f32,
                    dist as f32,
                    angle as f32,
                    radius.atan2(dist) as f32,
                ]);
                data.legs.push([
                    legs[0].x as f32,
                    legs[0].y as f32,
                    legs[1].x as f32,
                    legs[1].y as f32,
                    p.leg_radius as f32,
                ]);
                count += 1;
            }
        }
        data.circle_num.push(count);
        data.timestamps.push(t);
        data.split.push(split);
    }
    data
}

/// Scene `k` (0-based) of a simulation with `seed`: `len` scans, drawn from
/// its own generator, so scenes can be drawn in any order or in parallel;
/// `validation` sets its `split` ([`validation_scenes`] decides it for a
/// whole simulation) and its timestamps are [`timestamp`]s.
pub fn simulate_scene(
    config: &SimConfig,
    seed: u64,
    k: usize,
    len: usize,
    validation: bool,
) -> SimData {
    // Both halves pass through SplitMix64's mixer, so (seed, scene) pairs
    // do not map onto each other by simple arithmetic (a plain
    // `seed ^ f(k)` let scene k of one seed be scene j of another).
    let base = SimRng::new(seed).next_u64();
    let mut rng = SimRng::new(SimRng::new(base.wrapping_add(k as u64)).next_u64());
    let mut data = scene(config, len, &mut rng);
    data.split.fill(u8::from(validation));
    for (step, t) in data.timestamps.iter_mut().enumerate() {
        *t = timestamp(config, k, step);
    }
    data
}

/// Seconds between the end of one scene and the start of the next: a cut
/// in time, so trackers and temporal models see each scene as its own
/// recording (the world changes completely between them).
pub const SCENE_GAP: f64 = 10.0;

/// The timestamp of scan `step` of scene `k`: from 1,700,000,000 s
/// (2023-11-14) at the sensor's rate, [`SCENE_GAP`] between scenes.
pub fn timestamp(config: &SimConfig, k: usize, step: usize) -> f64 {
    let len = config.scene_length.max(1);
    1_700_000_000.0 + (k * len + step) as f64 * config.scan_period + k as f64 * SCENE_GAP
}

/// Which of `scenes` scenes are validation scenes: exactly
/// `round(fraction * scenes)` of them, chosen by a permutation seeded with
/// `seed` (so the share is what was asked for, not a coin flip per scene).
pub fn validation_scenes(seed: u64, scenes: usize, fraction: f64) -> Vec<bool> {
    let fraction = if fraction.is_nan() {
        0.0
    } else {
        fraction.clamp(0.0, 1.0)
    };
    let count = ((fraction * scenes as f64).round() as usize).min(scenes);
    // Partial Fisher-Yates over the smaller side.
    let (pick, mark) = if count <= scenes - count {
        (count, true)
    } else {
        (scenes - count, false)
    };
    let mut out = vec![!mark; scenes];
    let mut order: Vec<usize> = (0..scenes).collect();
    let mut rng = SimRng::new(SimRng::new(seed ^ 0x5EED_5A1E_0F5C_E4E5).next_u64());
    for i in 0..pick {
        let j = i + (rng.next_u64() % (scenes - i) as u64) as usize;
        order.swap(i, j);
        out[order[i]] = mark;
    }
    out
}

/// Most range values one simulation may hold (2^30 float32, 4 GiB): the
/// front ends refuse larger requests before allocating.
pub const MAX_VALUES: usize = 1 << 30;

/// Scenes in order as one data set: rows re-indexed, everything else as
/// the scenes hold it.
pub fn join_scenes(config: &SimConfig, scenes: Vec<SimData>) -> SimData {
    let scans: usize = scenes.iter().map(|s| s.circle_idx.len()).sum();
    let g = &config.geometry;
    let mut data = SimData {
        scans: Vec::with_capacity(scans * g.num_beams()),
        num_beams: g.num_beams(),
        timestamps: Vec::with_capacity(scans),
        circles: Vec::new(),
        circle_idx: Vec::with_capacity(scans),
        circle_num: Vec::with_capacity(scans),
        split: Vec::with_capacity(scans),
        legs: Vec::new(),
    };
    for part in scenes {
        let offset = data.circles.len() as u32;
        data.scans.extend(part.scans);
        data.circle_idx
            .extend(part.circle_idx.iter().map(|i| i + offset));
        data.circle_num.extend(part.circle_num);
        data.circles.extend(part.circles);
        data.legs.extend(part.legs);
        data.split.extend(part.split);
        data.timestamps.extend(part.timestamps);
    }
    data
}

/// Draws `scans` scans from `config` with `seed`, in scenes of
/// `config.scene_length` scans ([`simulate_scene`], drawn in parallel; the
/// result does not depend on the number of threads), exactly
/// `round(validation_fraction * scenes)` of them validation scenes, joined
/// ([`join_scenes`]).
pub fn simulate(config: &SimConfig, scans: usize, seed: u64) -> SimData {
    use rayon::prelude::*;
    let len = config.scene_length.max(1);
    let scenes = scans.div_ceil(len);
    let validation = validation_scenes(seed, scenes, config.validation_fraction);
    let parts: Vec<SimData> = (0..scenes)
        .into_par_iter()
        .map(|k| simulate_scene(config, seed, k, len.min(scans - k * len), validation[k]))
        .collect();
    join_scenes(config, parts)
}

/// Revision of the generator: bumped whenever the same seed and settings
/// would give different data (a test pins a hash of the output), and
/// recorded in every simulated file's `settings`.
pub const GENERATOR_REVISION: u32 = 2;

/// Per-beam person labels of one scan, the FROG labelling tool's rule: a
/// beam is a person beam (1) when its point (a finite range) lies inside an
/// annotated circle, `(x, y, radius)`. The same rule serves real FROG files
/// and simulated ones (LFE-Peaks training targets).
pub fn segmentation_labels(
    geometry: &ScanGeometry,
    ranges: &[f32],
    circles: &[(f32, f32, f32)],
) -> Vec<u8> {
    ranges
        .iter()
        .enumerate()
        .map(|(i, &r)| {
            if !r.is_finite() {
                return 0;
            }
            let p = crate::geometry::polar_to_point(r as f64, geometry.beam_angle(i));
            u8::from(circles.iter().any(|&(x, y, radius)| {
                let (dx, dy) = (p.x as f64 - x as f64, p.y as f64 - y as f64);
                dx * dx + dy * dy <= radius as f64 * radius as f64
            }))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_match_hand_computed_cases() {
        let v = Vec2::new;
        assert_eq!(
            point_segment_distance(v(0.0, 1.0), v(-1.0, 0.0), v(1.0, 0.0)),
            1.0
        );
        assert_eq!(
            point_segment_distance(v(3.0, 4.0), v(-1.0, 0.0), v(0.0, 0.0)),
            5.0
        );
        assert_eq!(
            segment_distance(v(-1.0, -1.0), v(1.0, 1.0), v(-1.0, 1.0), v(1.0, -1.0)),
            0.0
        );
        assert_eq!(
            segment_distance(v(0.0, 0.0), v(1.0, 0.0), v(0.0, 2.0), v(1.0, 2.0)),
            2.0
        );
        // A T that does not touch.
        assert!(
            (segment_distance(v(0.0, 0.0), v(2.0, 0.0), v(1.0, 0.5), v(1.0, 3.0)) - 0.5).abs()
                < 1e-15
        );
        let circle = Shape::Circle {
            centre: v(0.0, 2.0),
            radius: 0.5,
        };
        assert_eq!(path_clearance(v(-1.0, 0.0), v(1.0, 0.0), &circle), 1.5);
    }

    /// Every scene's people keep to free space at every scan: legs clear of
    /// walls, objects, each other and the robot, and a driving robot clear
    /// of the world, checked pose by pose (not by the placement's algebra).
    #[test]
    fn people_and_robot_stay_in_free_space() {
        // Blobs too: up to 0.25 m wide, they need the most room.
        let config = SimConfig {
            people: (4, 12),
            groups: 0.6,
            moving_sensor: 0.7,
            blob_people: 0.3,
            ..SimConfig::new(ScanGeometry::frog())
        };
        let len = 40;
        let mut placed = 0;
        let mut driving = 0;
        for seed in 0..150u64 {
            let mut rng = SimRng::new(seed);
            let world = world(&config, &mut rng);
            let duration = len as f64 * config.scan_period;
            let motion = sensor_motion(&config, &world, duration, &mut rng);
            let track = sensor_track(motion, duration, track_samples(motion.0, duration));
            let crowd = people(&config, &world, &track, duration, &mut rng);
            placed += crowd.len();
            driving += usize::from(motion.0 > 0.0);
            for step in 0..=len {
                let t = step as f64 * config.scan_period;
                let pose = SensorPose::driving(motion.0, motion.1, motion.2, t);
                let robot = Vec2::new(pose.x, pose.y);
                for shape in &world.shapes {
                    assert!(
                        path_clearance(robot, robot, shape) >= ROBOT_RADIUS - 1e-9,
                        "seed {seed}: the robot touches {shape:?} at t = {t}"
                    );
                }
                let legs: Vec<(Vec2, f64, usize)> = crowd
                    .iter()
                    .enumerate()
                    .flat_map(|(k, p)| p.position(t).legs(t).map(|l| (l, p.leg_radius, k)))
                    .collect();
                for (i, &(leg, r, owner)) in legs.iter().enumerate() {
                    for shape in &world.shapes {
                        assert!(
                            path_clearance(leg, leg, shape) >= r,
                            "seed {seed}: a leg at {leg:?} inside {shape:?} at t = {t}"
                        );
                    }
                    assert!((leg.x - robot.x).hypot(leg.y - robot.y) >= r + ROBOT_RADIUS - 1e-9);
                    for &(other, r2, other_owner) in &legs[i + 1..] {
                        if other_owner == owner {
                            continue; // the same person's other leg
                        }
                        let d = (leg.x - other.x).hypot(leg.y - other.y);
                        assert!(
                            d >= r + r2 - 1e-9,
                            "seed {seed}: legs overlap ({d} m) at t = {t}"
                        );
                    }
                }
            }
        }
        assert!(
            placed > 150 * 4,
            "crowded scenes still hold people: {placed}"
        );
        assert!(driving > 50, "most drawn drives fit: {driving} of 150");
    }

    #[test]
    fn a_driving_sensor_moves_along_its_heading() {
        // Straight: along the heading, facing it.
        let p = SensorPose::driving(1.0, 0.5, 0.0, 2.0);
        assert!(
            (p.x - 2.0 * 0.5f64.cos()).abs() < 1e-12 && (p.y - 2.0 * 0.5f64.sin()).abs() < 1e-12
        );
        assert_eq!(p.yaw, 0.5);
        // Turning: at every moment the velocity points along the yaw.
        let (v, h, w) = (0.8, -1.0, 0.3);
        for k in 0..20 {
            let t = k as f64 * 0.37;
            let (a, b) = (
                SensorPose::driving(v, h, w, t),
                SensorPose::driving(v, h, w, t + 1e-6),
            );
            let dir = (b.y - a.y).atan2(b.x - a.x);
            assert!(wrap_angle(dir - a.yaw).abs() < 1e-4, "t = {t}");
            let speed = (b.x - a.x).hypot(b.y - a.y) / 1e-6;
            assert!((speed - v).abs() < 1e-4);
        }
        // A point ahead of the sensor is seen ahead.
        let seen = p.point(Vec2::new(
            p.x + 3.0 * 0.5f64.cos(),
            p.y + 3.0 * 0.5f64.sin(),
        ));
        assert!((seen.x - 3.0).abs() < 1e-9 && seen.y.abs() < 1e-9);
    }
}
