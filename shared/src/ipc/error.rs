//! What went wrong talking to iceoryx2: the operation and the service, with iceoryx2's own error
//! kept as the cause (one variant per iceoryx2 error type, all small `Copy` enums).

use iceoryx2::node::NodeCreationFailure;
use iceoryx2::port::client::RequestSendError;
use iceoryx2::port::listener::{ListenerCreateError, ListenerWaitError};
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::{ReceiveError, SendError};
use iceoryx2::prelude::SemanticStringError;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::builder::request_response::RequestResponseOpenOrCreateError;
use iceoryx2::service::port_factory::client::ClientCreateError;
use iceoryx2::service::port_factory::server::ServerCreateError;
use iceoryx2::service::service_name::ServiceNameError;
use iceoryx2::service::ServiceListError;

/// What went wrong talking to iceoryx2.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IpcError {
    #[error("cannot create the iceoryx2 node `{node}`: {cause}")]
    Node { node: String, cause: IpcCause },
    #[error("cannot open or create service {service}: {cause}")]
    Service { service: String, cause: IpcCause },
    #[error("{service} already has its publisher: another process of this role runs for this rig")]
    SecondPublisher { service: String },
    #[error("cannot create a port on {service}: {cause}")]
    Port { service: String, cause: IpcCause },
    #[error("cannot send on {service}: {cause}")]
    Send { service: String, cause: IpcCause },
    #[error("cannot receive on {service}: {cause}")]
    Receive { service: String, cause: IpcCause },
    /// A client's call failed below the channel; iceoryx2 says only "internal error" when the
    /// rig belongs to another user, so the message says what to check.
    #[error("cannot reach {service}: {cause} (a rig's shared memory is owner-only: run as the user the rig's services run as)")]
    Client { service: String, cause: IpcCause },
}

macro_rules! causes {
    ($($variant:ident($ty:ty),)*) => {
        /// iceoryx2's error, as it gave it.
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum IpcCause {
            $($variant($ty),)*
        }

        $(impl From<$ty> for IpcCause {
            fn from(e: $ty) -> Self {
                IpcCause::$variant(e)
            }
        })*

        impl std::fmt::Display for IpcCause {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                match self {
                    $(IpcCause::$variant(e) => write!(f, "{e:?}"),)*
                }
            }
        }
    };
}

causes! {
    Name(SemanticStringError),
    ServiceName(ServiceNameError),
    NodeCreation(NodeCreationFailure),
    PublishSubscribe(PublishSubscribeOpenOrCreateError),
    Event(EventOpenOrCreateError),
    RequestResponse(RequestResponseOpenOrCreateError),
    ServiceList(ServiceListError),
    PublisherCreate(PublisherCreateError),
    SubscriberCreate(SubscriberCreateError),
    NotifierCreate(NotifierCreateError),
    ListenerCreate(ListenerCreateError),
    ServerCreate(ServerCreateError),
    ClientCreate(ClientCreateError),
    Send(SendError),
    RequestSend(RequestSendError),
    Notify(NotifierNotifyError),
    Receive(ReceiveError),
    Wait(ListenerWaitError),
}

impl std::error::Error for IpcCause {}
