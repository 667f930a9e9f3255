//! The world's state between the HIL processes: the drives process owns the true objects (it
//! moves them with the gripper) and publishes them; the camera process renders the latest.
//! An iceoryx2 publish-subscribe service of JSON bytes (`[u8]`, the true objects as core's
//! serde `ObjectSet`), history 1 so a late subscriber gets the current state with the next publication
//! (the drives process publishes every 20 ms).

use gpmp_core::geometry::object::ObjectSet;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

/// The service the world is published on.
pub const WORLD_SERVICE: &str = "gpmp/hil/world";
/// Largest state published (bytes).
const MAX_BYTES: usize = 256 * 1024;

fn node() -> Result<Node<ipc::Service>, String> {
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| format!("iceoryx2 node: {e:?}"))
}

fn service(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [u8], ()>,
    String,
> {
    let n: ServiceName = name
        .try_into()
        .map_err(|e| format!("service name '{name}': {e:?}"))?;
    node.service_builder(&n)
        .publish_subscribe::<[u8]>()
        .history_size(1)
        .subscriber_max_buffer_size(2)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| format!("world service '{name}': {e:?}"))
}

/// The drives process's end.
pub struct WorldPublisher {
    _node: Node<ipc::Service>,
    publisher: Publisher<ipc::Service, [u8], ()>,
}

impl WorldPublisher {
    /// A publisher on `name`.
    pub fn new(name: &str) -> Result<Self, String> {
        let node = node()?;
        let publisher = service(&node, name)?
            .publisher_builder()
            .initial_max_slice_len(MAX_BYTES)
            .create()
            .map_err(|e| format!("world publisher: {e:?}"))?;
        Ok(Self {
            _node: node,
            publisher,
        })
    }

    /// Publishes the true objects.
    pub fn publish(&self, truth: &ObjectSet) -> Result<(), String> {
        let bytes = serde_json::to_vec(truth).map_err(|e| e.to_string())?;
        if bytes.len() > MAX_BYTES {
            return Err(format!("world state of {} bytes", bytes.len()));
        }
        let s = self
            .publisher
            .loan_slice_uninit(bytes.len())
            .map_err(|e| format!("loan: {e:?}"))?;
        s.write_from_slice(&bytes)
            .send()
            .map_err(|e| format!("send: {e:?}"))?;
        Ok(())
    }
}

/// The camera process's end.
pub struct WorldSubscriber {
    _node: Node<ipc::Service>,
    subscriber: Subscriber<ipc::Service, [u8], ()>,
}

impl WorldSubscriber {
    /// A subscriber on `name`.
    pub fn new(name: &str) -> Result<Self, String> {
        let node = node()?;
        let subscriber = service(&node, name)?
            .subscriber_builder()
            .create()
            .map_err(|e| format!("world subscriber: {e:?}"))?;
        Ok(Self {
            _node: node,
            subscriber,
        })
    }

    /// The newest state since the last call, if any.
    pub fn latest(&self) -> Result<Option<ObjectSet>, String> {
        let mut newest = None;
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(|e| format!("receive: {e:?}"))?
        {
            newest = Some(serde_json::from_slice(s.payload()).map_err(|e| e.to_string())?);
        }
        Ok(newest)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gpmp_core::geometry::math::Pose;
    use gpmp_core::geometry::object::Object;
    use gpmp_core::geometry::primitive::{Primitive, Shape};

    #[test]
    fn the_camera_side_gets_the_latest_world_even_when_it_subscribes_late() {
        let name = format!("gpmp/test/world/{}", std::process::id());
        let p = WorldPublisher::new(&name).unwrap();
        let mut w = ObjectSet::new();
        w.push(Object::single(Primitive::new(
            Shape::Sphere { radius: 0.05 },
            Pose::translation(0.1, 0.2, 0.05),
        )))
        .unwrap();
        p.publish(&w).unwrap();
        let s = WorldSubscriber::new(&name).unwrap();
        // The publisher hands its history to a new subscriber when it next sends.
        p.publish(&w).unwrap();
        assert_eq!(s.latest().unwrap(), Some(w.clone()));
        assert_eq!(s.latest().unwrap(), None);
        *w.get_mut(0) = w
            .get(0)
            .translated(&gpmp_core::geometry::math::Vec3::new(0.3, 0.0, 0.0));
        p.publish(&w).unwrap();
        p.publish(&w).unwrap();
        assert_eq!(s.latest().unwrap(), Some(w));
    }
}
