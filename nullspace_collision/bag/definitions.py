# SPDX-License-Identifier: BSD-3-Clause
"""Message definitions: rosbags type stores built from the text a bag carries.

Reading decodes every message with a type store built from the bag's own definition (the MCAP
Schema record), so a bag is read as it was written even when its types differ from the
installed ones. Writing takes definitions from rosbags' bundled ROS 2 Jazzy type store, which
needs no ROS installation and gives the same text on every machine.
"""

from __future__ import annotations

from functools import cache
from typing import Any

from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ..exceptions import BagFormatError, InvalidValue

__all__ = [
    'bag_typestore',
    'deserialize',
    'jazzy_typestore',
    'message_definition',
    'same_definition',
]


@cache
def jazzy_typestore() -> Typestore:
    """Return rosbags' type store of the ROS 2 Jazzy message types (built once)."""
    return get_typestore(Stores.ROS2_JAZZY)


def message_definition(msgtype: str) -> str:
    """Return the ros2msg text of a standard type with its dependencies (MCAP convention).

    Raises:
        InvalidValue: the type is not one of the ROS 2 Jazzy types that rosbags knows.
    """
    store = jazzy_typestore()
    if msgtype not in store.fielddefs:
        raise InvalidValue(
            'msgtype', repr(msgtype),
            'a ROS 2 Jazzy message type known to rosbags (pkg/msg/Type), or pass msgdef',
        )
    return str(store.generate_msgdef(msgtype, ros_version=2)[0])


def bag_typestore(msgtype: str, encoding: str, data: bytes) -> Typestore:
    """Build a type store from a bag's definition of ``msgtype``.

    Types the definition refers to but does not contain are the Jazzy ones (a bag may hold a
    bare ``.msg`` text); an empty definition means the Jazzy type.

    Args:
        msgtype: the type name, ``pkg/msg/Type``.
        encoding: the schema encoding, ``ros2msg``, ``ros2idl`` or empty.
        data: the definition text (UTF-8).

    Raises:
        BagFormatError: the definition does not parse, or it refers to a type that neither it
            nor the Jazzy store defines; the message says which.
    """
    jazzy = jazzy_typestore()
    if not data.strip():
        if msgtype in jazzy.fielddefs:
            return jazzy
        msg = f'the bag holds no definition of {msgtype} and it is not a ROS 2 Jazzy type'
        raise BagFormatError(msg)
    if encoding not in ('ros2msg', 'ros2idl', 'omgidl'):
        msg = f'unsupported definition encoding {encoding!r} (expected ros2msg or ros2idl)'
        raise BagFormatError(msg)
    try:
        text = data.decode('utf-8')
        types = get_types_from_msg(text, msgtype) if encoding == 'ros2msg' else \
            get_types_from_idl(text)
    except Exception as err:  # rosbags' parser raises several kinds on bad text
        msg = f'the bag\'s {encoding} definition of {msgtype} does not parse: {err}'
        raise BagFormatError(msg) from err
    if msgtype not in types:
        msg = f'the bag\'s definition named {msgtype} does not define {msgtype}'
        raise BagFormatError(msg)
    store = get_typestore(Stores.EMPTY)
    store.fielddefs.update({k: v for k, v in jazzy.fielddefs.items() if k not in types})
    store.types.update({k: jazzy.types[k] for k in store.fielddefs})
    try:
        store.register(types)
        store.hash_rihs01(msgtype)  # walks every referenced type
    except KeyError as err:
        msg = f'the bag\'s definition of {msgtype} refers to unknown type {err.args[0]}'
        raise BagFormatError(msg) from err
    except Exception as err:
        msg = f'the bag\'s definition of {msgtype} is inconsistent: {err}'
        raise BagFormatError(msg) from err
    return store


def same_definition(store: Typestore, reference: Typestore, msgtype: str) -> bool:
    """Tell whether ``msgtype`` has the same fields, recursively, in both (rosbags' RIHS01)."""
    try:
        return bool(store.hash_rihs01(msgtype) == reference.hash_rihs01(msgtype))
    except KeyError:
        return False


def deserialize(store: Typestore, data: bytes, msgtype: str) -> Any:
    """Deserialize CDR into a rosbags message, tolerating trailing bytes.

    rosbags' ``Typestore.deserialize_cdr`` rejects a message with more than 3 bytes after its
    last field; ``rmw_serialize`` (``rclpy.serialization.serialize_message``) leaves the
    buffer at Fast-CDR's size *estimate*, so such bytes occur in real data. This calls the
    same generated deserializer without that check.

    Raises:
        BagFormatError: not CDR, or the bytes do not decode as ``msgtype``.
    """
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        msg = f'not CDR (encapsulation header {bytes(data[:4]).hex() or "missing"})'
        raise BagFormatError(msg)
    try:
        msgdef = store.get_msgdef(msgtype)
        func = msgdef.deserialize_cdr_le if data[1] else msgdef.deserialize_cdr_be
        message, _ = func(memoryview(data)[4:], 0, msgdef.cls, store)
    except Exception as err:  # struct.error, IndexError, UnicodeDecodeError, ValueError...
        msg = f'does not decode as {msgtype} ({type(err).__name__}: {err})'
        raise BagFormatError(msg) from err
    return message
