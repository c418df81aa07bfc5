//! The Rerun SDK under the names the `rerun` crate gives it (its `sdk` feature: `rerun/src/sdk.rs`
//! at 0.36.3), re-exported from `re_sdk` and `re_sdk_types`. Depending on those two directly keeps
//! the `rerun` crate's cloud client (OAuth over AWS-LC and ring, gRPC catalogue, entity database)
//! out of the build: logging never calls it, and its C code was minutes of a clean build.
//!
//! Every file that logs writes `use crate::rerun_log::sdk as rerun;` and then `rerun::Points3D`,
//! as Rerun's own documentation does.

pub use re_sdk::*;

/// Transform helpers, for use with [`archetypes::Transform3D`].
pub mod transform {
    pub use re_sdk_types::datatypes::{Angle, Quaternion, RotationAxisAngle};
}

/// Coordinate system helpers, for use with [`components::ViewCoordinates`].
pub mod coordinates {
    pub use re_sdk_types::view_coordinates::{Axis3, Handedness, Sign, SignedAxis3};
}

pub use re_sdk_types::{archetypes, components, datatypes};

pub use prelude::*;

/// The rerun crate's prelude: every archetype, and the components and datatypes with unique names.
mod prelude {
    pub use re_sdk_types::archetypes::*;
    pub use re_sdk_types::components::{
        AlbedoFactor, Color, FillMode, HalfSize2D, HalfSize3D, ImageFormat, LineStrip2D,
        LineStrip3D, MediaType, Position2D, Position3D, Radius, Scale3D, Text, TextLogLevel,
        TransformRelation, TriangleIndices, Vector2D, Vector3D,
    };
    pub use re_sdk_types::datatypes::{
        Angle, AnnotationInfo, ChannelDatatype, ClassDescription, ColorModel, Float32,
        KeypointPair, Mat3x3, PixelFormat, Quaternion, Rgba32, RotationAxisAngle, TensorBuffer,
        TensorData, Vec2D, Vec3D, Vec4D,
    };
    pub use re_sdk_types::{AnyValues, DynamicArchetype, Rotation3D};
}
